//! Subcommands of the `critic` binary besides training (`critic --algo ...`).

pub mod bench;
