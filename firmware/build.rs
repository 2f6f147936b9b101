//! For the MCU binary only: memory.x where cortex-m-rt's link.x finds it, and the link scripts
//! (set here rather than in .cargo/config.toml so that a build from the workspace root links).
fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=memory.x");
    let target = std::env::var("TARGET").unwrap_or_default();
    // Only the board build links; the search path would reach crates that use the library.
    if !target.starts_with("thumbv7em") || std::env::var_os("CARGO_FEATURE_BOARD").is_none() {
        return Ok(());
    }
    let out = std::path::PathBuf::from(std::env::var_os("OUT_DIR").ok_or("cargo sets OUT_DIR")?);
    std::fs::copy("memory.x", out.join("memory.x"))
        .map_err(|e| format!("cannot copy memory.x into {}: {e}", out.display()))?;
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rustc-link-arg-bins=--nmagic");
    println!("cargo:rustc-link-arg-bins=-Tlink.x");
    println!("cargo:rustc-link-arg-bins=-Tdefmt.x");
    Ok(())
}
