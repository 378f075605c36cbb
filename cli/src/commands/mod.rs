//! Subcommands of the `critic` binary besides training (`critic --algo ...`), each in its own
//! module: `critic bench`, `critic bench-memory`, `critic sweep`, `critic plot`.

pub mod bench;
pub mod bench_memory;
pub mod plot;
pub mod slurm;
pub mod sweep;
