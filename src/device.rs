//! Choosing the Burn backend a run computes on.
//!
//! In Burn 0.22 a [`Device`] chooses the backend at run time, so a backend is a setting of the
//! run, not a type parameter. critic trains on the device's autodiff form and rolls out on the
//! plain one.
//!
//! | name | backend | cargo feature |
//! |---|---|---|
//! | `flex` (or `cpu`) | Burn's pure-Rust CPU backend (SIMD, rayon) | always on |
//! | `ndarray` | burn-ndarray (CPU; deprecated upstream in favour of flex) | `ndarray` |
//! | `wgpu`, `wgpu:cpu`, `wgpu:N` | wgpu: the best adapter, a CPU adapter (Mesa's llvmpipe), or discrete GPU `N` | `wgpu` |
//! | `vulkan`, `vulkan:cpu`, `vulkan:N` | wgpu pinned to Vulkan (`Device::vulkan`), the same adapters | `vulkan` |
//! | `cuda`, `cuda:N` | CUDA device 0 or `N` | `cuda` |
//! | `given` | a device a program handed to [`crate::TrainerBuilder::device`] that has none of these names (Metal, ROCm, CubeCL's CPU runtime, ...) | - |
//!
//! Every build accepts every name; a backend that was not compiled in is refused at start-up
//! with the feature to rebuild with, and one that has no device at run time (no Vulkan adapter,
//! no NVIDIA driver) is refused at start-up too ([`DeviceSpec::open`]), never at the first tensor
//! operation. Burn's `fusion` and `autotune` stay off: runs must repeat bit for bit.
//!
//! A Burn program that holds a [`Device`] of its own hands it to
//! [`crate::TrainerBuilder::device`]; [`DeviceSpec::of`] is the name its config records.

use std::fmt;

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

/// A backend and device critic can run on (see the module docs for the names).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum DeviceSpec {
    /// Burn's pure-Rust `flex` CPU backend.
    #[default]
    Flex,
    /// burn-ndarray (CPU).
    NdArray,
    /// wgpu on the given adapter.
    Wgpu(WgpuAdapter),
    /// wgpu pinned to Vulkan, on the given adapter.
    Vulkan(WgpuAdapter),
    /// CUDA device `index`.
    Cuda(usize),
    /// A device given to [`crate::TrainerBuilder::device`] that has no other name here: only
    /// a program that gives it again can resume such a run.
    Given,
}

/// Which wgpu adapter to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WgpuAdapter {
    /// The best adapter wgpu finds (`wgpu`).
    Default,
    /// A CPU adapter such as Mesa's llvmpipe (`wgpu:cpu`).
    Cpu,
    /// Discrete GPU `N` (`wgpu:N`).
    Discrete(usize),
}

/// How many [`quietly`] calls are under way.
static QUIET: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// The message of the first panic, on any thread, while a [`quietly`] call was under way.
static FIRST_QUIET_PANIC: std::sync::Mutex<Option<String>> = std::sync::Mutex::new(None);

/// A panic payload's message, if it is a string.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> Option<String> {
    payload
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
}

/// Runs `f`, catching a panic without the panic hook printing it: backends report a missing
/// device by panicking, on the probing thread or on a device thread of their own. The
/// process's panic hook is wrapped once (the first time), never swapped back and forth, so a
/// hook the program sets stays set; while a probe is under way (a moment at start-up) the
/// wrapper prints no panic message, and it hands every other panic to the hook it wrapped.
/// On a panic, the error is the first panic's message on any thread during the call (a device
/// thread's "no such adapter", where the probing thread only sees its channel close), else the
/// payload's.
fn quietly<T>(f: impl FnOnce() -> T + std::panic::UnwindSafe) -> Result<T, Option<String>> {
    use std::sync::atomic::Ordering;
    static WRAP: std::sync::Once = std::sync::Once::new();
    WRAP.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if QUIET.load(Ordering::SeqCst) == 0 {
                previous(info);
            } else if let Ok(mut first) = FIRST_QUIET_PANIC.lock() {
                first.get_or_insert_with(|| {
                    panic_message(info.payload()).unwrap_or_else(|| info.to_string())
                });
            }
        }));
    });
    let first = || FIRST_QUIET_PANIC.lock().ok().and_then(|mut m| m.take());
    QUIET.fetch_add(1, Ordering::SeqCst);
    first();
    let result = std::panic::catch_unwind(f);
    QUIET.fetch_sub(1, Ordering::SeqCst);
    let first = first();
    result.map_err(|payload| first.or_else(|| panic_message(payload.as_ref())))
}

impl fmt::Display for DeviceSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeviceSpec::Flex => write!(f, "flex"),
            DeviceSpec::NdArray => write!(f, "ndarray"),
            DeviceSpec::Wgpu(WgpuAdapter::Default) => write!(f, "wgpu"),
            DeviceSpec::Wgpu(WgpuAdapter::Cpu) => write!(f, "wgpu:cpu"),
            DeviceSpec::Wgpu(WgpuAdapter::Discrete(n)) => write!(f, "wgpu:{n}"),
            DeviceSpec::Vulkan(WgpuAdapter::Default) => write!(f, "vulkan"),
            DeviceSpec::Vulkan(WgpuAdapter::Cpu) => write!(f, "vulkan:cpu"),
            DeviceSpec::Vulkan(WgpuAdapter::Discrete(n)) => write!(f, "vulkan:{n}"),
            DeviceSpec::Cuda(0) => write!(f, "cuda"),
            DeviceSpec::Cuda(n) => write!(f, "cuda:{n}"),
            DeviceSpec::Given => write!(f, "given"),
        }
    }
}

impl From<DeviceSpec> for String {
    fn from(b: DeviceSpec) -> Self {
        b.to_string()
    }
}

impl TryFrom<String> for DeviceSpec {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        DeviceSpec::parse(&s)
    }
}

/// Why a backend cannot be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DeviceError {
    /// The backend's cargo feature is off in this build.
    #[error(
        "device `{device}`: critic was built without the `{feature}` feature; rebuild with `--features {feature}`"
    )]
    NotCompiled {
        /// The device asked for.
        device: String,
        /// The feature that provides it.
        feature: &'static str,
    },
    /// The backend is compiled in but has no usable device on this machine.
    #[error("device `{device}` is not available on this machine: {reason}; {fix}")]
    Unavailable {
        /// The device asked for.
        device: String,
        /// What went wrong.
        reason: String,
        /// What to install or choose instead.
        fix: &'static str,
    },
    /// The run computed on a device its program gave ([`DeviceSpec::Given`]), which has no
    /// name to open it by.
    #[error(
        "device `given`: this run computed on a device its program handed to \
         TrainerBuilder::device, which has no name critic can open; resume it from a program \
         that gives its device again, or choose one (`--device flex`, or `device = \"flex\"`)"
    )]
    Given,
}

impl DeviceSpec {
    /// Names accepted on the command line and in config files (`N` is a device index).
    pub const NAMES: [&'static str; 10] = [
        "flex",
        "cpu",
        "ndarray",
        "wgpu",
        "wgpu:cpu",
        "wgpu:N",
        "vulkan",
        "vulkan:cpu",
        "vulkan:N",
        "cuda[:N]",
    ];

    /// Parses a backend name: `flex`, `cpu`, `ndarray`, `wgpu`, `wgpu:cpu`, `wgpu:N`,
    /// `vulkan`, `vulkan:cpu`, `vulkan:N`, `cuda`, `cuda:N`, or `given` (a run whose program
    /// gave its device).
    pub fn parse(name: &str) -> Result<Self, String> {
        let index = |s: &str| s.parse::<usize>().ok();
        Ok(match name.split_once(':') {
            None => match name {
                "flex" | "cpu" => DeviceSpec::Flex,
                "ndarray" => DeviceSpec::NdArray,
                "wgpu" => DeviceSpec::Wgpu(WgpuAdapter::Default),
                "vulkan" => DeviceSpec::Vulkan(WgpuAdapter::Default),
                "cuda" => DeviceSpec::Cuda(0),
                "given" => DeviceSpec::Given,
                _ => return Err(unknown(name)),
            },
            Some(("wgpu", "cpu")) => DeviceSpec::Wgpu(WgpuAdapter::Cpu),
            Some(("wgpu", n)) if index(n).is_some() => {
                DeviceSpec::Wgpu(WgpuAdapter::Discrete(index(n).unwrap_or(0)))
            }
            Some(("vulkan", "cpu")) => DeviceSpec::Vulkan(WgpuAdapter::Cpu),
            Some(("vulkan", n)) if index(n).is_some() => {
                DeviceSpec::Vulkan(WgpuAdapter::Discrete(index(n).unwrap_or(0)))
            }
            Some(("cuda", n)) if index(n).is_some() => DeviceSpec::Cuda(index(n).unwrap_or(0)),
            _ => return Err(unknown(name)),
        })
    }

    /// The cargo feature that compiles this backend in (`None` for flex, always there).
    pub fn feature(&self) -> Option<&'static str> {
        match self {
            DeviceSpec::Flex | DeviceSpec::Given => None,
            DeviceSpec::NdArray => Some("ndarray"),
            DeviceSpec::Wgpu(_) => Some("wgpu"),
            DeviceSpec::Vulkan(_) => Some("vulkan"),
            DeviceSpec::Cuda(_) => Some("cuda"),
        }
    }

    /// Whether this build has the backend.
    pub fn is_compiled(&self) -> bool {
        match self {
            DeviceSpec::Flex | DeviceSpec::Given => true,
            DeviceSpec::NdArray => cfg!(feature = "ndarray"),
            DeviceSpec::Wgpu(_) => cfg!(feature = "wgpu"),
            DeviceSpec::Vulkan(_) => cfg!(feature = "vulkan"),
            DeviceSpec::Cuda(_) => cfg!(feature = "cuda"),
        }
    }

    /// An error unless this build has the backend.
    pub fn check_compiled(&self) -> Result<(), DeviceError> {
        match self.feature() {
            Some(feature) if !self.is_compiled() => Err(DeviceError::NotCompiled {
                device: self.to_string(),
                feature,
            }),
            _ => Ok(()),
        }
    }

    /// The plain (no-autodiff) device of this backend; lazy: nothing is opened yet (see
    /// [`DeviceSpec::open`]).
    pub fn device(&self) -> Result<Device, DeviceError> {
        self.check_compiled()?;
        Ok(match *self {
            DeviceSpec::Given => return Err(DeviceError::Given),
            DeviceSpec::Flex => Device::flex(),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)]
            DeviceSpec::NdArray => Device::ndarray(),
            #[cfg(feature = "wgpu")]
            DeviceSpec::Wgpu(adapter) => Device::wgpu(adapter.kind()),
            #[cfg(feature = "vulkan")]
            DeviceSpec::Vulkan(adapter) => Device::vulkan(adapter.kind()),
            #[cfg(feature = "cuda")]
            DeviceSpec::Cuda(n) => Device::cuda(n),
            #[allow(unreachable_patterns)]
            _ => unreachable!("check_compiled refused {self}"),
        })
    }

    /// The device, opened and checked with a small computation, so that a backend without a
    /// device on this machine is refused here with what to install, not later mid-run.
    ///
    /// A wgpu or Vulkan adapter that is not there is found by listing the adapters (Burn's
    /// `Device::enumerate`), without starting the backend or unwinding a panic; the test
    /// computation then catches what the listing cannot tell (a driver that fails to start,
    /// and a CUDA device, which Burn reports by panicking).
    pub fn open(&self) -> Result<Device, DeviceError> {
        let device = self.device()?;
        if *self == DeviceSpec::Flex {
            return Ok(device);
        }
        #[cfg(feature = "wgpu")]
        if let Some(listed) = self.listed_adapters() {
            let present = match self {
                DeviceSpec::Wgpu(WgpuAdapter::Default)
                | DeviceSpec::Vulkan(WgpuAdapter::Default) => !listed.is_empty(),
                _ => listed.contains(&device),
            };
            if !present {
                let names: Vec<String> = listed
                    .iter()
                    .map(|d| match DeviceSpec::of(d) {
                        DeviceSpec::Given => format!("{d:?}"),
                        spec => format!("`{spec}`"),
                    })
                    .collect();
                return Err(self.unavailable(format!(
                    "wgpu lists no such adapter (it lists {})",
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                )));
            }
        }
        let probe = device.clone();
        // Backends report a missing device by panicking; keep that panic's message for ours,
        // without printing it (only this thread's panics during the probe are quiet).
        let result = quietly(move || {
            let t = burn::tensor::Tensor::<1>::from_floats([1.0, 2.0, 3.0], &probe);
            t.sum().into_scalar::<f32>()
        });
        match result {
            Ok(6.0) => Ok(device),
            Ok(v) => Err(self.unavailable(format!("a test sum gave {v}, not 6"))),
            Err(reason) => {
                Err(self
                    .unavailable(reason.unwrap_or_else(|| "the backend failed to start".into())))
            }
        }
    }

    /// The adapters wgpu lists for this device's graphics API (`None` where this is not a wgpu
    /// or Vulkan device).
    #[cfg(feature = "wgpu")]
    fn listed_adapters(&self) -> Option<Vec<Device>> {
        use burn::tensor::DeviceType;
        match self {
            DeviceSpec::Wgpu(_) => Some(Device::enumerate(DeviceType::Wgpu).into_vec()),
            #[cfg(feature = "vulkan")]
            DeviceSpec::Vulkan(_) => Some(Device::enumerate(DeviceType::Vulkan).into_vec()),
            _ => None,
        }
    }

    /// The name of `device`, a device a program made itself: what a config records of it.
    /// [`DeviceSpec::Given`] where it has none of the names here (Metal, ROCm, CubeCL's CPU
    /// runtime, a wgpu device of the program's own setup). Autodiff makes no difference.
    pub fn of(device: &Device) -> DeviceSpec {
        let device = device.clone().without_autodiff();
        let mut named: Vec<DeviceSpec> = vec![DeviceSpec::Flex];
        let adapters = || {
            [WgpuAdapter::Default, WgpuAdapter::Cpu]
                .into_iter()
                .chain((0..MAX_INDEX).map(WgpuAdapter::Discrete))
        };
        if cfg!(feature = "ndarray") {
            named.push(DeviceSpec::NdArray);
        }
        if cfg!(feature = "wgpu") {
            named.extend(adapters().map(DeviceSpec::Wgpu));
        }
        if cfg!(feature = "vulkan") {
            named.extend(adapters().map(DeviceSpec::Vulkan));
        }
        if cfg!(feature = "cuda") {
            named.extend((0..MAX_INDEX).map(DeviceSpec::Cuda));
        }
        named
            .into_iter()
            .find(|spec| spec.device().is_ok_and(|d| d == device))
            .unwrap_or(DeviceSpec::Given)
    }

    fn unavailable(&self, reason: String) -> DeviceError {
        let fix = match self {
            DeviceSpec::Wgpu(_) | DeviceSpec::Vulkan(_) => {
                "install a GPU driver with Vulkan support, or Mesa's software Vulkan driver for \
                 the CPU (`apt-get install mesa-vulkan-drivers`, device \"llvmpipe\", then \
                 `--device wgpu:cpu`)"
            }
            DeviceSpec::Cuda(_) => {
                "install the NVIDIA driver and the CUDA toolkit, check `nvidia-smi`, or choose \
                 another device (`--device flex`)"
            }
            _ => "choose another device (`--device flex`)",
        };
        let reason = reason.lines().next().unwrap_or_default();
        DeviceError::Unavailable {
            device: self.to_string(),
            reason: wgpu_adapter_reason(reason).unwrap_or_else(|| reason.to_string()),
            fix,
        }
    }

    /// Whether tensors of this device compute on flex, where critic's own tanh is faster than
    /// Burn's (see [`crate::flex::tanh::tanh`]).
    pub fn is_flex(device: &Device) -> bool {
        *device == Device::flex()
    }
}

/// wgpu's "no such adapter" error (`AdapterUnavailable { .., message: "No Discrete GPU device
/// found, adapters [AdapterInfo { name: "llvmpipe ..", .., device_type: Cpu, .. }] }`) said
/// briefly: its message and each adapter's name and type. `None` for any other error.
fn wgpu_adapter_reason(raw: &str) -> Option<String> {
    let message = raw.split_once("message: \"")?.1;
    let (message, adapters) = message.split_once(", adapters [").unwrap_or((message, ""));
    let field = |text: &str, key: &str, ends: &[char]| {
        let value = text.split_once(key)?.1;
        let end = value.find(ends).unwrap_or(value.len());
        Some(value[..end].to_string())
    };
    let found: Vec<String> = adapters
        .split("AdapterInfo {")
        .skip(1)
        .filter_map(|a| {
            let name = field(a, "name: \\\"", &['\\', '"'])?;
            let kind = field(a, "device_type: ", &[',', ' ', '}']).unwrap_or_default();
            Some(format!("{kind} adapter {name}"))
        })
        .collect();
    Some(match found.is_empty() {
        true => message.trim_end_matches(['"', ' ', '}']).to_string(),
        false => format!("{message}; wgpu's adapters: {}", found.join(", ")),
    })
}

/// Device indices [`DeviceSpec::of`] looks among.
const MAX_INDEX: usize = 16;

impl WgpuAdapter {
    /// Burn's name of this adapter.
    #[cfg(feature = "wgpu")]
    fn kind(self) -> burn::tensor::DeviceKind {
        use burn::tensor::DeviceKind;
        match self {
            WgpuAdapter::Default => DeviceKind::DefaultDevice,
            WgpuAdapter::Cpu => DeviceKind::Cpu,
            WgpuAdapter::Discrete(n) => DeviceKind::DiscreteGpu(n),
        }
    }
}

fn unknown(name: &str) -> String {
    format!(
        "unknown device `{name}`; known devices: flex (or cpu), ndarray, wgpu, wgpu:cpu, wgpu:N, \
         vulkan, vulkan:cpu, vulkan:N, cuda, cuda:N"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_print_back() {
        for name in [
            "flex",
            "ndarray",
            "wgpu",
            "wgpu:cpu",
            "wgpu:2",
            "vulkan",
            "vulkan:cpu",
            "vulkan:1",
            "cuda",
            "cuda:3",
            "given",
        ] {
            assert_eq!(DeviceSpec::parse(name).unwrap().to_string(), name);
        }
        assert_eq!(DeviceSpec::parse("cpu").unwrap(), DeviceSpec::Flex);
        for bad in ["tpu", "wgpu:x", "vulkan:", "cuda:", "flex:1", ""] {
            let err = DeviceSpec::parse(bad).unwrap_err();
            assert!(err.contains("known devices"), "{err}");
        }
    }

    #[test]
    fn wgpus_missing_adapter_error_is_said_briefly() {
        let raw = r#"Unable to acquire wgpu device: AdapterUnavailable { device: WgpuDevice { kind: DiscreteGpu(1), backend: Auto }, message: "No Discrete GPU device found, adapters [AdapterInfo { name: \"llvmpipe (LLVM 15.0.6, 256 bits)\", vendor: 65541, device: 0, device_type: Cpu, driver: \"llvmpipe\" }]" }"#;
        assert_eq!(
            wgpu_adapter_reason(raw).unwrap(),
            "No Discrete GPU device found; wgpu's adapters: Cpu adapter llvmpipe (LLVM 15.0.6, 256 bits)"
        );
        assert_eq!(wgpu_adapter_reason("no GPU"), None);
    }

    #[test]
    fn a_backend_not_compiled_in_names_its_feature() {
        for b in [
            DeviceSpec::NdArray,
            DeviceSpec::Wgpu(WgpuAdapter::Cpu),
            DeviceSpec::Vulkan(WgpuAdapter::Cpu),
            DeviceSpec::Cuda(0),
        ] {
            if !b.is_compiled() {
                let err = b.device().unwrap_err().to_string();
                let feature = b.feature().unwrap();
                assert!(
                    err.contains(&format!("built without the `{feature}` feature"))
                        && err.contains(&format!("--features {feature}")),
                    "{err}"
                );
            }
        }
        assert!(DeviceSpec::Flex.open().is_ok());
    }

    #[test]
    fn a_device_a_program_made_is_named_by_what_opens_it_again() {
        assert_eq!(DeviceSpec::of(&Device::flex()), DeviceSpec::Flex);
        assert_eq!(DeviceSpec::of(&Device::flex().autodiff()), DeviceSpec::Flex);
        #[cfg(feature = "wgpu")]
        for spec in [
            DeviceSpec::Wgpu(WgpuAdapter::Cpu),
            DeviceSpec::Wgpu(WgpuAdapter::Discrete(3)),
        ] {
            assert_eq!(DeviceSpec::of(&spec.device().unwrap()), spec);
        }
        assert_eq!(
            DeviceSpec::Given.device().unwrap_err(),
            DeviceError::Given,
            "a given device has no name to open"
        );
    }
}
