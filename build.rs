//! With the `gymnasium` feature, the binary embeds the libpython it was built against: record
//! that library's folder as an rpath, so the binary loads the same libpython at run time (a
//! pyenv or custom-prefix Python is not on the loader's default path).
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let unix = matches!(
        std::env::var("CARGO_CFG_TARGET_OS").as_deref(),
        Ok("linux" | "macos")
    );
    if unix
        && std::env::var_os("CARGO_FEATURE_GYMNASIUM").is_some()
        && let Some(dir) = pyo3_build_config::get().lib_dir()
    {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
