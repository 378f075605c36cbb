//! The `critic` command line, as a library: [`main`] is the whole `critic` binary.
//!
//! A program that registers envs of its own ([`critic::envs::register`]) and then calls
//! [`main`] is a `critic` that knows them: `my-bin --env MyEnv-v0`, `my-bin sweep --envs
//! MyEnv-v0`, `my-bin --evaluate RUN`, `my-bin plot` (a sweep starts its runs with the same
//! binary, so they know the envs too).
//!
//! ```no_run
//! fn main() -> anyhow::Result<()> {
//!     // critic::envs::register("MyEnv-v0", || Ok(Box::new(MyEnv::new())))?;
//!     critic_cli::main()
//! }
//! ```

mod commands;

pub(crate) use commands::train::{SWEEP_GONE_SIGNAL, SWEEP_PID_VAR, start_python_if_needed};

/// The `critic` command with this process's arguments (`std::env::args`): trains, resumes,
/// evaluates, or runs a subcommand (`sweep`, `sweep-task`, `plot`, `bench`, `bench-memory`),
/// each in its own module of `commands/`. Call it first in `main`, before any thread starts:
/// it sets `BURN_DEVICE` for this process where that is unset (see
/// [`load_optimizer_state_on_the_cpu`]).
pub fn main() -> anyhow::Result<()> {
    critic::flex::alloc::keep_large_allocations_in_heap();
    load_optimizer_state_on_the_cpu();
    // As OsStrings: a path that is not UTF-8 is an argument like any (`std::env::args` panics).
    let rest = || std::env::args_os().skip(2);
    let command = std::env::args_os().nth(1);
    match command.as_ref().and_then(|c| c.to_str()) {
        Some("bench") => commands::bench::main(rest()),
        Some("bench-memory") => commands::bench_memory::main(rest()),
        Some("sweep") => commands::sweep::main(rest()),
        Some("sweep-task") => commands::sweep::task_main(rest()),
        Some("plot") => commands::plot::main(rest()),
        _ => commands::train::main(),
    }
}

/// Burn's optimizer puts the Adam state it loads from a checkpoint on `Device::default()`, and
/// moves it to the network's device at the next step. Without `BURN_DEVICE` that default is the
/// first GPU backend compiled in, so every `--resume` would start wgpu for nothing (and on a
/// machine without a display, its probe prints `XDG_RUNTIME_DIR is invalid`). With
/// `BURN_DEVICE=flex` the state loads on the CPU, whatever device the run trains on. A value
/// the user set is kept.
fn load_optimizer_state_on_the_cpu() {
    if std::env::var_os("BURN_DEVICE").is_none() {
        // SAFETY: called first in `main`, before this process starts any thread.
        unsafe { std::env::set_var("BURN_DEVICE", "flex") };
    }
}
