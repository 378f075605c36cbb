// With the `gymnasium` feature, the binary embeds the libpython it was built against: record
// that library's folder as an rpath, so the binary loads the same libpython at run time (a
// pyenv or custom-prefix Python is not on the loader's default path).
//
// With the `mujoco` feature, the native MuJoCo envs link the pinned wheel's libmujoco (found
// through `MUJOCO_DYNAMIC_LINK_DIR`, see .cargo/config.toml): record the wheel's folder as an
// rpath too, so the binary finds `libmujoco.so.3.3.7` without `LD_LIBRARY_PATH`.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let unix = matches!(
        std::env::var("CARGO_CFG_TARGET_OS").as_deref(),
        Ok("linux" | "macos")
    );
    #[cfg(feature = "gymnasium")]
    if unix && let Some(dir) = pyo3_build_config::get().lib_dir() {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if unix
        && std::env::var_os("CARGO_FEATURE_MUJOCO").is_some()
        && let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR")
        && let Ok(lib) = std::fs::canonicalize(std::path::Path::new(&dir).join("libmujoco.so"))
        && let Some(wheel) = lib.parent()
    {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", wheel.display());
    }
}
