//! Finding the Python venv, putting it on the embedded interpreter's path, and checking that the
//! interpreter and Gymnasium are the ones critic expects.

use std::ffi::OsString;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock, PoisonError};

use pyo3::prelude::*;
use pyo3::sync::MutexExt;
use pyo3::types::PyDict;

use crate::EnvError;

/// The Gymnasium version critic is pinned to (`requirements.txt`); [`python_setup`] refuses
/// any other.
pub const GYMNASIUM_VERSION: &str = "1.2.3";
/// The MuJoCo version critic is pinned to (`requirements.txt`); checked when a MuJoCo env is
/// made.
pub const MUJOCO_VERSION: &str = "3.3.7";
/// The numpy version critic is pinned to (`requirements.txt`); reported, not enforced.
pub const NUMPY_VERSION: &str = "2.3.5";

/// Environment variable naming the venv to use (after an explicit path, before `VIRTUAL_ENV`).
pub const VENV_ENV_VAR: &str = "CRITIC_VENV";

/// What to run to get a working venv, appended to every setup error.
pub(crate) const SETUP_HINT: &str = "to create the venv, run `bash scripts/setup-python.sh` in \
    the critic repository (or by hand: `python3 -m venv .venv && .venv/bin/pip install -r \
    requirements.txt`); to use a venv elsewhere, pass `--python-venv PATH` or set \
    `CRITIC_VENV=PATH`";

/// Where the venv [`python_setup`] uses was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VenvSource {
    /// The path given to [`python_setup`] (the CLI's `--python-venv`).
    Argument,
    /// The `CRITIC_VENV` environment variable.
    CriticVenvVar,
    /// The `VIRTUAL_ENV` environment variable (an activated venv).
    VirtualEnvVar,
    /// A `.venv` in the current directory or one of its parents.
    CurrentDirectory,
    /// The `.venv` of the critic source tree this binary was built from.
    SourceTree,
}

impl fmt::Display for VenvSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            VenvSource::Argument => "given as --python-venv",
            VenvSource::CriticVenvVar => "from CRITIC_VENV",
            VenvSource::VirtualEnvVar => "from VIRTUAL_ENV",
            VenvSource::CurrentDirectory => "the .venv of the current directory or a parent",
            VenvSource::SourceTree => "the .venv of the critic source tree",
        })
    }
}

/// What [`python_setup`] found and checked.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PythonInfo {
    /// The venv's directory (canonical).
    pub venv: PathBuf,
    /// How it was found.
    pub source: VenvSource,
    /// Its site-packages directory, now first on the embedded interpreter's `sys.path`.
    pub site_packages: PathBuf,
    /// The embedded interpreter's version (`sys.version_info`, like `"3.11.2"`): the libpython
    /// this binary loaded.
    pub python_version: String,
    /// The Python version the venv was made with (`version` in its `pyvenv.cfg`).
    pub venv_python_version: String,
    /// `gymnasium.__version__` (always [`GYMNASIUM_VERSION`]).
    pub gymnasium_version: String,
    /// `numpy.__version__`.
    pub numpy_version: String,
}

impl fmt::Display for PythonInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Python {} (embedded), venv {} ({}, made with Python {}), gymnasium {}, numpy {}",
            self.python_version,
            self.venv.display(),
            self.source,
            self.venv_python_version,
            self.gymnasium_version,
            self.numpy_version
        )
    }
}

/// The setup of this process, once done: read without blocking, so that a thread attached to
/// the interpreter never waits on it.
static SETUP: OnceLock<PythonInfo> = OnceLock::new();
/// Serialises setups; only taken with `lock_py_attached`, which waits detached from the
/// interpreter (the thread doing the setup runs Python code, which needs the GIL).
static SETUP_LOCK: Mutex<()> = Mutex::new(());

/// Prepares the embedded Python for Gymnasium envs, once per process; [`super::GymEnv::make`]
/// calls it with `None` if nobody did before.
///
/// The venv is, in this order: `venv` if given; the `CRITIC_VENV` environment variable;
/// `VIRTUAL_ENV`; a `.venv` directory in the current directory or any parent; the `.venv` of
/// the critic source tree this binary was built from. (An explicit path or variable that does
/// not point to a venv is an error, not a reason to look further.) Then:
///
/// 1. The venv's Python version (`pyvenv.cfg`) must have the major.minor version of the
///    embedded interpreter, which is the libpython this binary linked against, not the venv's
///    `python` executable.
/// 2. The venv's site-packages goes first on `sys.path` (embedded CPython finds a venv through
///    `PATH`, not `VIRTUAL_ENV`, so it has to be added by hand). Unless the venv's
///    `pyvenv.cfg` says `include-system-site-packages = true`, the system's site-packages
///    leave `sys.path`, as they would for the venv's own `python`.
/// 3. `import gymnasium` must work and give [`GYMNASIUM_VERSION`].
///
/// The first successful call wins: a later call with `None` or the same venv returns the same
/// [`PythonInfo`]; one with a different venv is an error. A failed call changes nothing that a
/// later call with a good venv cannot fix. Every error is an [`EnvError::Python`] saying what to
/// run. Each call also keeps the calling thread's Python thread state alive (see
/// [`super::with_python`]).
pub fn python_setup(venv: Option<&Path>) -> Result<PythonInfo, EnvError> {
    if let Some(info) = SETUP.get() {
        // Keep this thread's Python thread state too (see `with_python`).
        super::with_python(|_| ());
        return already_set_up(info, venv);
    }
    // Find the venv before starting Python: a missing venv is the common failure.
    let located = locate_venv(
        venv,
        std::env::var_os(VENV_ENV_VAR),
        std::env::var_os("VIRTUAL_ENV"),
        std::env::current_dir().ok(),
        &source_tree_dir(),
    )
    .map_err(EnvError::Python)?;
    super::with_python(|py| {
        let _serial = SETUP_LOCK
            .lock_py_attached(py)
            .unwrap_or_else(PoisonError::into_inner);
        if let Some(info) = SETUP.get() {
            return already_set_up(info, venv);
        }
        let info = set_up(py, &located).map_err(EnvError::Python)?;
        Ok(SETUP.get_or_init(|| info).clone())
    })
}

/// What [`python_setup`] found, if it has succeeded in this process.
pub fn python_info() -> Option<PythonInfo> {
    SETUP.get().cloned()
}

/// [`python_setup`] with the default search, unless it already succeeded.
pub(crate) fn ensure_python() -> Result<(), EnvError> {
    if SETUP.get().is_some() {
        return Ok(());
    }
    python_setup(None).map(|_| ())
}

fn already_set_up(info: &PythonInfo, venv: Option<&Path>) -> Result<PythonInfo, EnvError> {
    match venv {
        Some(path) if canonical(path) != info.venv => Err(EnvError::Python(format!(
            "Python is already set up with the venv {} ({}); it cannot switch to {} in the same \
             process: choose the venv once, before the first Gymnasium env is made",
            info.venv.display(),
            info.source,
            path.display()
        ))),
        _ => Ok(info.clone()),
    }
}

/// The directory above this crate: the critic source tree.
fn source_tree_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")),
        Path::to_path_buf,
    )
}

fn canonical(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}

/// A venv found on disk, before Python is involved.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct LocatedVenv {
    pub venv: PathBuf,
    pub source: VenvSource,
    pub site_packages: PathBuf,
    /// `version` (or uv's `version_info`) from pyvenv.cfg.
    pub python_version: String,
    pub include_system_site_packages: bool,
}

/// Finds the venv in the order [`python_setup`] documents; the environment comes in as
/// arguments so tests can call this.
pub(crate) fn locate_venv(
    explicit: Option<&Path>,
    critic_venv: Option<OsString>,
    virtual_env: Option<OsString>,
    cwd: Option<PathBuf>,
    source_tree: &Path,
) -> Result<LocatedVenv, String> {
    let named = [
        (explicit.map(Path::to_path_buf), VenvSource::Argument),
        (
            critic_venv.filter(|v| !v.is_empty()).map(PathBuf::from),
            VenvSource::CriticVenvVar,
        ),
        (
            virtual_env.filter(|v| !v.is_empty()).map(PathBuf::from),
            VenvSource::VirtualEnvVar,
        ),
    ];
    for (path, source) in named {
        if let Some(path) = path {
            let path = match (&cwd, path.is_relative()) {
                (Some(cwd), true) => cwd.join(path),
                _ => path,
            };
            return read_venv(&path, source);
        }
    }
    let mut looked = Vec::new();
    if let Some(cwd) = &cwd {
        for dir in cwd.ancestors() {
            let candidate = dir.join(".venv");
            if candidate.join("pyvenv.cfg").is_file() {
                return read_venv(&candidate, VenvSource::CurrentDirectory);
            }
        }
        looked.push(format!(
            "a .venv in {} or any parent directory",
            cwd.display()
        ));
    }
    let candidate = source_tree.join(".venv");
    if candidate.join("pyvenv.cfg").is_file() {
        return read_venv(&candidate, VenvSource::SourceTree);
    }
    looked.push(candidate.display().to_string());
    Err(format!(
        "Gymnasium envs need the Python venv with critic's pinned packages \
         (gymnasium=={GYMNASIUM_VERSION}, mujoco=={MUJOCO_VERSION}), and none was found: \
         no --python-venv, CRITIC_VENV or VIRTUAL_ENV, and no venv at {}; {SETUP_HINT}",
        looked.join(" nor at ")
    ))
}

/// Reads the venv at `path`: its pyvenv.cfg and its site-packages.
fn read_venv(path: &Path, source: VenvSource) -> Result<LocatedVenv, String> {
    let cfg_path = path.join("pyvenv.cfg");
    let cfg = std::fs::read_to_string(&cfg_path).map_err(|e| {
        format!(
            "the Python venv {} ({source}) is not usable: cannot read {}: {e}; {SETUP_HINT}",
            path.display(),
            cfg_path.display()
        )
    })?;
    let value = |key: &str| {
        cfg.lines().find_map(|line| {
            let (k, v) = line.split_once('=')?;
            (k.trim() == key).then(|| v.trim().to_string())
        })
    };
    let python_version = value("version")
        .or_else(|| value("version_info"))
        .ok_or_else(|| {
            format!(
                "the Python venv {} ({source}) has no `version` in {}; recreate it: {SETUP_HINT}",
                path.display(),
                cfg_path.display()
            )
        })?;
    let include_system_site_packages =
        value("include-system-site-packages").is_some_and(|v| v.eq_ignore_ascii_case("true"));
    let venv = canonical(path);
    let site_packages = find_site_packages(&venv, &python_version).ok_or_else(|| {
        format!(
            "the Python venv {} ({source}) has no site-packages directory (looked for \
             lib/python{}/site-packages); recreate it: {SETUP_HINT}",
            venv.display(),
            major_minor(&python_version)
        )
    })?;
    Ok(LocatedVenv {
        venv,
        source,
        site_packages,
        python_version,
        include_system_site_packages,
    })
}

/// `"3.11"` of `"3.11.7"`.
fn major_minor(version: &str) -> String {
    version.split('.').take(2).collect::<Vec<_>>().join(".")
}

fn find_site_packages(venv: &Path, version: &str) -> Option<PathBuf> {
    let exact = venv
        .join("lib")
        .join(format!("python{}", major_minor(version)))
        .join("site-packages");
    if exact.is_dir() {
        return Some(exact);
    }
    let windows = venv.join("Lib").join("site-packages");
    if windows.is_dir() {
        return Some(windows);
    }
    // Any lib/python*/site-packages (a venv made by an odd tool).
    std::fs::read_dir(venv.join("lib"))
        .ok()?
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with("python"))
        .map(|e| e.path().join("site-packages"))
        .find(|p| p.is_dir())
}

/// Puts the venv on `sys.path` and checks the interpreter and Gymnasium.
fn set_up(py: Python<'_>, venv: &LocatedVenv) -> Result<PythonInfo, String> {
    let sys = py
        .import("sys")
        .map_err(|e| format!("the embedded Python cannot import sys: {e}"))?;
    let version_info = || -> PyResult<(u32, u32, u32)> {
        let v = sys.getattr("version_info")?;
        Ok((
            v.getattr("major")?.extract()?,
            v.getattr("minor")?.extract()?,
            v.getattr("micro")?.extract()?,
        ))
    };
    let (major, minor, micro) = version_info()
        .map_err(|e| format!("the embedded Python has no readable sys.version_info: {e}"))?;
    let python_version = format!("{major}.{minor}.{micro}");
    let embedded = format!("{major}.{minor}");
    if major_minor(&venv.python_version) != embedded {
        let base = sys
            .getattr("base_prefix")
            .map(|p| p.to_string())
            .unwrap_or_default();
        return Err(format!(
            "the Python venv {} ({}) was made with Python {}, but this build of critic embeds \
             Python {python_version} (the libpython it is linked against, prefix {base}), and \
             packages built for one Python minor version do not load in another. Either \
             recreate the venv with Python {embedded}: `rm -rf {venv} && PYTHON=python{embedded} \
             bash scripts/setup-python.sh {venv}`, or rebuild critic against the venv's Python: \
             `PYO3_PYTHON={venv}/bin/python cargo build --release`",
            venv.venv.display(),
            venv.source,
            venv.python_version,
            venv = venv.venv.display(),
        ));
    }
    let site_packages = venv.site_packages.to_string_lossy().into_owned();
    let locals = PyDict::new(py);
    locals
        .set_item("site_packages", &site_packages)
        .and_then(|_| locals.set_item("include_system", venv.include_system_site_packages))
        .and_then(|_| py.run(ADD_SITE_PACKAGES, Some(&locals), None))
        .map_err(|e| {
            format!(
                "could not add {site_packages} to the embedded Python's sys.path: {}",
                super::convert::describe_py_err(py, &e)
            )
        })?;

    let install = format!(
        "install critic's pinned packages into it: `bash scripts/setup-python.sh {venv}` in the \
         critic repository (or `{venv}/bin/pip install -r requirements.txt`); to use another \
         venv, pass `--python-venv PATH` or set `CRITIC_VENV=PATH`",
        venv = venv.venv.display()
    );
    let gymnasium = py.import("gymnasium").map_err(|e| {
        format!(
            "cannot import gymnasium from the Python venv {} ({}): {}; {install}",
            venv.venv.display(),
            venv.source,
            super::convert::describe_py_err(py, &e)
        )
    })?;
    let version = module_version(&gymnasium);
    if version != GYMNASIUM_VERSION {
        let file = gymnasium
            .getattr("__file__")
            .map(|f| f.to_string())
            .unwrap_or_default();
        return Err(format!(
            "critic needs gymnasium=={GYMNASIUM_VERSION}, but the Python venv {} ({}) has \
             gymnasium {version} (at {file}); {install}",
            venv.venv.display(),
            venv.source,
        ));
    }
    let numpy_version = py
        .import("numpy")
        .map(|m| module_version(&m))
        .map_err(|e| {
            format!(
                "cannot import numpy from the Python venv {}: {}; {install}",
                venv.venv.display(),
                super::convert::describe_py_err(py, &e)
            )
        })?;
    Ok(PythonInfo {
        venv: venv.venv.clone(),
        source: venv.source,
        site_packages: venv.site_packages.clone(),
        python_version,
        venv_python_version: venv.python_version.clone(),
        gymnasium_version: version,
        numpy_version,
    })
}

fn module_version(module: &Bound<'_, PyModule>) -> String {
    module
        .getattr("__version__")
        .map(|v| v.to_string())
        .unwrap_or_else(|_| "(no __version__)".into())
}

/// Puts `site_packages` (and what its .pth files add) first on `sys.path`; drops the system's
/// site-packages unless `include_system`, as the venv's own interpreter would.
const ADD_SITE_PACKAGES: &std::ffi::CStr = cr#"
import site
import sys

before = list(sys.path)
if not include_system:
    drop = set()
    try:
        drop.update(site.getsitepackages())
    except Exception:
        pass
    try:
        drop.add(site.getusersitepackages())
    except Exception:
        pass
    drop.discard(site_packages)
    before = [p for p in before if p not in drop]
sys.path[:] = before
if site_packages not in sys.path:
    site.addsitedir(site_packages)
    added = [p for p in sys.path if p not in before]
    sys.path[:] = added + before
"#;

/// Whether the MuJoCo check passed in this process.
static MUJOCO_CHECKED: Mutex<bool> = Mutex::new(false);

/// Checks, once, that `import mujoco` works and gives [`MUJOCO_VERSION`], and that Gymnasium's
/// MuJoCo envs import (they need `imageio` too); `id` names the env in the error.
pub(crate) fn check_mujoco(py: Python<'_>, id: &str) -> Result<(), EnvError> {
    let mut checked = MUJOCO_CHECKED
        .lock_py_attached(py)
        .unwrap_or_else(PoisonError::into_inner);
    if *checked {
        return Ok(());
    }
    let venv = python_info().map_or_else(|| "the venv".into(), |i| i.venv.display().to_string());
    let hint = format!(
        "install the pinned packages of requirements.txt: `bash scripts/setup-python.sh {venv}` \
         in the critic repository (or `{venv}/bin/pip install -r requirements.txt`)"
    );
    let mut gl = choose_mujoco_gl(py);
    let mut imported = py.import("mujoco");
    if imported.is_err() && gl.chosen_by_critic {
        // The backend critic picked broke the import (a GL library half there): import mujoco
        // with its own default instead, so that at least training works.
        gl = undo_mujoco_gl(py, &gl);
        imported = py.import("mujoco");
    }
    let _ = MUJOCO_GL.set(gl);
    let mujoco = imported.map_err(|e| {
        EnvError::Python(format!(
            "env `{id}` is a MuJoCo env, but `import mujoco` failed in the Python venv {venv}: \
             {}; {hint}",
            super::convert::describe_py_err(py, &e)
        ))
    })?;
    let version = module_version(&mujoco);
    if version != MUJOCO_VERSION {
        return Err(EnvError::Python(format!(
            "env `{id}` is a MuJoCo env, and critic needs mujoco=={MUJOCO_VERSION} (its dynamics \
             are pinned), but the Python venv {venv} has mujoco {version}; {hint}"
        )));
    }
    py.import("gymnasium.envs.mujoco").map_err(|e| {
        EnvError::Python(format!(
            "env `{id}` is a MuJoCo env, but Gymnasium's MuJoCo envs do not import in the Python \
             venv {venv}: {}; {hint}",
            super::convert::describe_py_err(py, &e)
        ))
    })?;
    *checked = true;
    Ok(())
}

/// MuJoCo's OpenGL backend (`MUJOCO_GL`) as it was when `mujoco` was first imported.
#[derive(Clone, Debug)]
pub(crate) struct MujocoGl {
    /// The value of `MUJOCO_GL`, if set.
    pub(crate) backend: Option<String>,
    /// Whether critic set it.
    pub(crate) chosen_by_critic: bool,
    /// How it came to be, for error messages.
    pub(crate) why: String,
    /// `PYOPENGL_PLATFORM` before critic chose (MuJoCo's EGL module sets it).
    pyopengl_before: Option<String>,
}

static MUJOCO_GL: OnceLock<MujocoGl> = OnceLock::new();

/// The OpenGL backend MuJoCo was imported with, once a MuJoCo env was made.
pub(crate) fn mujoco_gl() -> Option<&'static MujocoGl> {
    MUJOCO_GL.get()
}

/// Picks MuJoCo's OpenGL backend, before the first `import mujoco` (which reads `MUJOCO_GL`):
/// a `MUJOCO_GL` the user set is kept; otherwise, on Linux, `egl` if `libEGL.so.1` and a GL
/// library load (headless rendering, GPU or Mesa's software one), else `osmesa` if
/// `libOSMesa` loads, else nothing (MuJoCo's default, GLFW, which needs a display).
///
/// Sets it through Python's `os.environ`, which also sets the process environment (`putenv`):
/// the interpreter copied the environment into `os.environ` when it started, in
/// [`python_setup`], so a Rust `std::env::set_var` now would not reach MuJoCo. This runs once,
/// under the make lock and attached to the interpreter; the only other threads that could read
/// the process environment meanwhile are the caller's own.
fn choose_mujoco_gl(py: Python<'_>) -> MujocoGl {
    let fallback = |why: String| MujocoGl {
        backend: std::env::var("MUJOCO_GL").ok(),
        chosen_by_critic: false,
        why,
        pyopengl_before: None,
    };
    // One dict as globals and locals, so that the snippet's functions see its imports.
    let locals = PyDict::new(py);
    if let Err(e) = py.run(CHOOSE_MUJOCO_GL, Some(&locals), None) {
        return fallback(format!(
            "critic could not choose one: {}",
            super::convert::describe_py_err(py, &e)
        ));
    }
    let get = |key: &str| -> Option<String> {
        locals
            .get_item(key)
            .ok()
            .flatten()
            .and_then(|v| v.extract().ok())
    };
    MujocoGl {
        backend: get("backend"),
        chosen_by_critic: get("chosen").is_some_and(|c| c == "yes"),
        why: get("why").unwrap_or_default(),
        pyopengl_before: get("pyopengl_before"),
    }
}

/// Clears a `MUJOCO_GL` critic set, and the modules a failed `import mujoco` left behind.
fn undo_mujoco_gl(py: Python<'_>, gl: &MujocoGl) -> MujocoGl {
    let locals = PyDict::new(py);
    let _ = locals.set_item("pyopengl_before", gl.pyopengl_before.as_deref());
    let _ = py.run(UNDO_MUJOCO_GL, Some(&locals), None);
    MujocoGl {
        backend: None,
        chosen_by_critic: false,
        why: format!(
            "critic chose `{}` ({}), but `import mujoco` failed with it, so it was unset",
            gl.backend.as_deref().unwrap_or(""),
            gl.why
        ),
        pyopengl_before: None,
    }
}

const CHOOSE_MUJOCO_GL: &std::ffi::CStr = cr#"
import ctypes, os, sys

def _loads(*names):
    for name in names:
        try:
            ctypes.CDLL(name)
            return name
        except OSError:
            pass
    return None

def _choose():
    user = os.environ.get("MUJOCO_GL")
    if user is not None:
        return user, "no", "MUJOCO_GL=%s was set before critic started" % user
    if "mujoco" in sys.modules:
        return None, "no", "mujoco was imported before critic could choose a backend"
    if not sys.platform.startswith("linux"):
        return None, "no", "MuJoCo's default backend for this system"
    egl = _loads("libEGL.so.1")
    gl = _loads("libOpenGL.so.0", "libGL.so.1")
    if egl and gl:
        os.environ["MUJOCO_GL"] = "egl"
        return "egl", "yes", "chosen by critic: %s and %s load" % (egl, gl)
    osmesa = _loads("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")
    if osmesa:
        os.environ["MUJOCO_GL"] = "osmesa"
        return "osmesa", "yes", "chosen by critic: %s loads (libEGL.so.1 or libOpenGL.so.0 does not)" % osmesa
    return None, "no", "neither EGL (libEGL.so.1 with libOpenGL.so.0 or libGL.so.1) nor OSMesa (libOSMesa.so) loads, so MuJoCo uses GLFW, which needs a display"

pyopengl_before = os.environ.get("PYOPENGL_PLATFORM")
backend, chosen, why = _choose()
"#;

const UNDO_MUJOCO_GL: &std::ffi::CStr = cr#"
import os, sys
os.environ.pop("MUJOCO_GL", None)
if pyopengl_before is None:
    os.environ.pop("PYOPENGL_PLATFORM", None)
else:
    os.environ["PYOPENGL_PLATFORM"] = pyopengl_before
for name in [m for m in sys.modules if m == "mujoco" or m.startswith(("mujoco.", "OpenGL"))]:
    del sys.modules[name]
"#;

#[cfg(test)]
mod tests {
    use super::*;

    /// The pins in requirements.txt, as `(name, version)`.
    fn requirement_pins() -> Vec<(String, String)> {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../requirements.txt");
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
        text.lines()
            .map(|l| l.split('#').next().unwrap().trim())
            .filter(|l| !l.is_empty())
            .filter_map(|l| l.split_once("=="))
            .map(|(n, v)| (n.trim().to_lowercase(), v.trim().to_string()))
            .collect()
    }

    #[test]
    fn pinned_versions_match_requirements_txt() {
        let pins = requirement_pins();
        for (name, expected) in [
            ("gymnasium", GYMNASIUM_VERSION),
            ("mujoco", MUJOCO_VERSION),
            ("numpy", NUMPY_VERSION),
        ] {
            let found = pins
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, v)| v.as_str());
            assert_eq!(
                found,
                Some(expected),
                "requirements.txt pins {name} to {found:?}, the const says {expected}"
            );
        }
    }

    /// A fresh directory under the system's temp dir.
    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "critic-envs-venv-test-{}-{name}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn fake_venv(at: &Path, version: &str) {
        std::fs::create_dir_all(
            at.join("lib")
                .join(format!("python{}", major_minor(version)))
                .join("site-packages"),
        )
        .unwrap();
        std::fs::write(
            at.join("pyvenv.cfg"),
            format!("home = /usr/bin\ninclude-system-site-packages = false\nversion = {version}\n"),
        )
        .unwrap();
    }

    #[test]
    fn venv_search_order() {
        let root = temp_dir("order");
        let (a, b, c) = (root.join("a"), root.join("b"), root.join("c"));
        for v in [&a, &b, &c] {
            fake_venv(v, "3.11.7");
        }
        let project = root.join("project");
        let nested = project.join("x").join("y");
        std::fs::create_dir_all(&nested).unwrap();
        fake_venv(&project.join(".venv"), "3.11.7");
        let tree = root.join("tree");
        fake_venv(&tree.join(".venv"), "3.12.1");
        let os = |p: &Path| Some(p.as_os_str().to_owned());

        let found = |e: Option<&Path>, cv, ve, cwd: Option<PathBuf>| {
            let l = locate_venv(e, cv, ve, cwd, &tree).unwrap();
            (l.venv, l.source)
        };
        assert_eq!(
            found(Some(&a), os(&b), os(&c), Some(nested.clone())),
            (canonical(&a), VenvSource::Argument)
        );
        assert_eq!(
            found(None, os(&b), os(&c), Some(nested.clone())),
            (canonical(&b), VenvSource::CriticVenvVar)
        );
        assert_eq!(
            found(None, Some("".into()), os(&c), Some(nested.clone())),
            (canonical(&c), VenvSource::VirtualEnvVar)
        );
        assert_eq!(
            found(None, None, None, Some(nested.clone())),
            (
                canonical(&project.join(".venv")),
                VenvSource::CurrentDirectory
            )
        );
        let elsewhere = root.join("elsewhere");
        std::fs::create_dir_all(&elsewhere).unwrap();
        let l = locate_venv(None, None, None, Some(elsewhere.clone()), &tree).unwrap();
        assert_eq!(l.source, VenvSource::SourceTree);
        assert_eq!(l.python_version, "3.12.1");
        assert!(l.site_packages.ends_with("lib/python3.12/site-packages"));
        assert!(!l.include_system_site_packages);

        // A relative explicit path is taken from the current directory.
        let l = locate_venv(Some(Path::new("a")), None, None, Some(root.clone()), &tree).unwrap();
        assert_eq!(l.venv, canonical(&a));
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn missing_venv_errors_say_what_to_run() {
        let root = temp_dir("missing");
        let tree = root.join("tree");
        // An explicit path that is no venv is an error, not a reason to look further.
        fake_venv(&root.join(".venv"), "3.11.7");
        let err = locate_venv(
            Some(&root.join("nope")),
            None,
            None,
            Some(root.clone()),
            &tree,
        )
        .unwrap_err();
        assert!(err.contains("given as --python-venv"), "{err}");
        assert!(err.contains("bash scripts/setup-python.sh"), "{err}");
        assert!(err.contains("CRITIC_VENV"), "{err}");
        let bare = temp_dir("bare");
        let err = locate_venv(None, None, None, Some(bare.clone()), &bare).unwrap_err();
        assert!(err.contains("none was found"), "{err}");
        assert!(err.contains("python3 -m venv .venv"), "{err}");
        assert!(err.contains("--python-venv PATH"), "{err}");
        std::fs::remove_dir_all(&root).unwrap();
        std::fs::remove_dir_all(&bare).unwrap();
    }
}
