//! Cost of the two-track plant per simulated second (RK4 at 1 ms, 1000 steps), on the
//! 62 km/h double-lane-change road with a 0.5 Hz sine steer. The multiple of real time is
//! 1 s divided by the reported time per iteration. Twice: as `Plant::advance` runs (the AVX2
//! build on a CPU that has it) and on the baseline instruction set, for the ratio.

use criterion::{Criterion, criterion_group, criterion_main};
use ddev_plant::{Commands, Friction, Plant};
use ddev_vehicle::State;
use ddev_vehicle::VehicleParams;
use std::hint::black_box;

/// `Plant::advance` or one of its builds.
type Advance = fn(&mut Plant, &Commands, usize);

fn plant_one_simulated_second(c: &mut Criterion) {
    let Ok(params) = VehicleParams::paper() else {
        return;
    };
    let init = State {
        vx_mps: 62.0 / 3.6,
        ..Default::default()
    };
    let mut group = c.benchmark_group("plant");
    let runs: [(&str, Advance); 2] = [
        ("two_track_rk4_1ms_one_simulated_second", Plant::advance),
        (
            "two_track_rk4_1ms_one_simulated_second_baseline_isa",
            Plant::advance_on_baseline,
        ),
    ];
    for (name, advance) in runs {
        group.bench_function(name, |b| {
            b.iter_batched_ref(
                || Plant::new(&params, Friction::Uniform { mu: 0.6 }, &init, 0.001),
                |plant| {
                    for k in 0..100 {
                        // a new command every 10 ms control tick, as in closed loop
                        let t = f64::from(k) * 0.01;
                        let u = Commands {
                            torque_nm: [40.0; 4],
                            delta_rad: 0.03 * (std::f64::consts::PI * t).sin(),
                        };
                        advance(plant, black_box(&u), 10);
                    }
                    black_box(plant.outputs(&Commands::default()))
                },
                criterion::BatchSize::SmallInput,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, plant_one_simulated_second);
criterion_main!(benches);
