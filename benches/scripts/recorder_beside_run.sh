#!/usr/bin/env bash
# docs/benchmarks.md "The systemd recorder beside a realtime run": state→CAN with and without
# a `ddev record` process (nice 19, as its unit runs it) beside a realtime run. Needs
# `cargo build --release -p ddev`; prints each run's latency lines.
set -u
cd "$(dirname "$0")/../.."
B=target/release/ddev
for round in 1 2; do
  for mode in rec off; do
    out=/tmp/brec_${round}_${mode}; rm -rf $out /tmp/brec_files
    $B run configs/deploy/realtime.toml --dyc --duration 20 --no-mcap --prefix brec${round}${mode}_ --out $out > /tmp/brec_${round}_${mode}.log 2>&1 &
    run=$!
    if [ $mode = rec ]; then
      while [ ! -f $out/run.toml ]; do sleep 0.05; done
      cp $out/run.toml /tmp/brec_spec.toml
      printf '\n[recording]\ndir = "/tmp/brec_files"\nmax_file_mib = 256\nmax_total_mib = 4096\nmin_free_mib = 1024\n' >> /tmp/brec_spec.toml
      nice -n 19 $B record --spec /tmp/brec_spec.toml 2> /tmp/brec_${round}_rec.rec &
      rec=$!
    fi
    wait $run
    [ $mode = rec ] && { kill -TERM $rec; wait $rec; }
    echo "== round $round $mode"; grep -E "state→CAN|ampc→dyc|deadline misses" /tmp/brec_${round}_${mode}.log
    [ $mode = rec ] && tail -1 /tmp/brec_${round}_rec.rec
  done
done
