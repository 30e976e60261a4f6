//! Embeds libtorch's directory in every binary of this crate (rpath), so `pgmorl`, the tests and
//! `cargo run` start from any shell without `LD_LIBRARY_PATH`. torch-sys reports the directory it
//! linked against through its `links = "tch"` key.
fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB")
        && std::env::var("CARGO_CFG_TARGET_OS").as_deref() != Ok("windows")
    {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
