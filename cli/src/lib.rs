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
/// each in its own module of `commands/`.
pub fn main() -> anyhow::Result<()> {
    critic::flex::alloc::keep_large_allocations_in_heap();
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
