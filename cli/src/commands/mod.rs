//! The commands of the `critic` binary, each in its own module: training (`critic --algo ...`,
//! [`train`]), `critic sweep` and `critic sweep-task` ([`sweep`], through [`slurm`] on a
//! cluster), `critic plot`, `critic bench`, `critic bench-memory`.

pub mod bench;
pub mod bench_memory;
pub mod plot;
pub mod slurm;
pub mod sweep;
pub mod train;
