//! The FMI logger callback a host hands to an FMU is C-variadic (printf-style); stable Rust
//! cannot define one, so `src/host/logger.c` formats the message and passes it to Rust.

fn main() {
    println!("cargo:rerun-if-changed=src/host/logger.c");
    cc::Build::new()
        .file("src/host/logger.c")
        .warnings(true)
        .compile("ddev_fmi2_logger");
}
