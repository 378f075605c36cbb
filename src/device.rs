//! Choosing the Burn backend a run computes on.
//!
//! In Burn 0.22 a [`Device`] chooses the backend at run time, so a backend is a setting of the
//! run, not a type parameter. critic trains on the device's autodiff form and rolls out on the
//! plain one.

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

/// The backends critic can run on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// Burn's pure-Rust `flex` CPU backend (SIMD, rayon).
    #[default]
    Flex,
}

impl Backend {
    /// Names accepted on the command line and in config files.
    pub const NAMES: [&'static str; 1] = ["flex"];

    /// The plain (no-autodiff) device of this backend.
    pub fn device(self) -> Device {
        match self {
            Backend::Flex => Device::flex(),
        }
    }

    /// Parses a backend name.
    pub fn parse(name: &str) -> Result<Self, String> {
        match name {
            "flex" | "cpu" => Ok(Backend::Flex),
            other => Err(format!(
                "unknown device `{other}`; known devices: {}",
                Self::NAMES.join(", ")
            )),
        }
    }
}
