//! The FMI logger callback a host hands to an FMU is C-variadic (printf-style); stable Rust
//! cannot define one, so `src/logger.c` formats the message and passes it to Rust.

fn main() {
    println!("cargo:rerun-if-changed=src/logger.c");
    // only the host side, which is Unix only, calls the shim (a Windows build is the FMU's DLL)
    if std::env::var_os("CARGO_CFG_UNIX").is_none() {
        return;
    }
    cc::Build::new()
        .file("src/logger.c")
        .warnings(true)
        .compile("ddev_fmi2_logger");
}
