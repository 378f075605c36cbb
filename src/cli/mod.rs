//! Subcommands of the `critic` binary besides training (`critic --algo ...`), each in its own
//! module: `critic bench`, `critic sweep`, `critic plot`.

pub mod bench;
pub mod plot;
pub mod sweep;
