//! Conversions between Gymnasium's Python objects and critic's types.

use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{IntoPyDict, PyBool, PyDict, PyFloat, PyInt, PyString, PyTuple};

use crate::{Action, BoxSpace, EnvError, Info, Space};

/// The float type of a Box action space, which action arrays are built with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum FloatDtype {
    F32,
    F64,
}

/// `TypeName: message`, with the module for non-builtin exceptions and the place it was raised.
pub(crate) fn describe_py_err(py: Python<'_>, err: &PyErr) -> String {
    let ty = err.get_type(py);
    let name = ty
        .qualname()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "Exception".into());
    let name = match ty.module().map(|m| m.to_string()) {
        Ok(module) if module != "builtins" => format!("{module}.{name}"),
        _ => name,
    };
    let message = err.value(py).to_string();
    let mut out = if message.is_empty() {
        name
    } else {
        format!("{name}: {message}")
    };
    if let Some(place) = raised_at(py, err) {
        out.push_str(&format!(" (raised at {place})"));
    }
    out
}

/// `file:line` of the innermost frame of the exception's traceback.
fn raised_at(py: Python<'_>, err: &PyErr) -> Option<String> {
    let mut tb = err.traceback(py)?.into_any();
    loop {
        let next = tb.getattr("tb_next").ok()?;
        if next.is_none() {
            break;
        }
        tb = next;
    }
    let file: String = tb
        .getattr("tb_frame")
        .and_then(|f| f.getattr("f_code"))
        .and_then(|c| c.getattr("co_filename"))
        .and_then(|f| f.extract())
        .ok()?;
    let line: u32 = tb.getattr("tb_lineno").and_then(|l| l.extract()).ok()?;
    Some(format!("{file}:{line}"))
}

/// A Python exception raised by env `id`, as [`EnvError::Other`].
pub(crate) fn other(py: Python<'_>, id: &str, what: &str, err: &PyErr) -> EnvError {
    EnvError::Other {
        env: id.to_string(),
        message: format!("{what} raised {}", describe_py_err(py, err)),
    }
}

/// The `numpy` module, imported once.
fn numpy_module(py: Python<'_>) -> PyResult<&Bound<'_, PyModule>> {
    static NUMPY: PyOnceLock<Py<PyModule>> = PyOnceLock::new();
    NUMPY
        .get_or_try_init(py, || py.import("numpy").map(Bound::unbind))
        .map(|m| m.bind(py))
}

/// `(numpy.floating, numpy.integer)`, for reading numpy scalars in info dicts.
fn numpy_scalar_types(py: Python<'_>) -> PyResult<&Bound<'_, PyTuple>> {
    static TYPES: PyOnceLock<Py<PyTuple>> = PyOnceLock::new();
    TYPES
        .get_or_try_init(py, || {
            let np = numpy_module(py)?;
            Ok(PyTuple::new(py, [np.getattr("floating")?, np.getattr("integer")?])?.unbind())
        })
        .map(|t| t.bind(py))
}

/// The values of an array-like (a numpy array of any shape, a Python number or sequence) as a
/// flat row-major `f64` vector. float64 and float32 arrays are read directly from their buffer;
/// anything else goes through `numpy.ascontiguousarray(x, dtype=float64)` first.
pub(crate) fn read_f64s(obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        if let Ok(r) = a.try_readonly()
            && let Ok(s) = r.as_slice()
        {
            return Ok(s.to_vec());
        }
    } else if let Ok(a) = obj.cast::<PyArrayDyn<f32>>()
        && let Ok(r) = a.try_readonly()
        && let Ok(s) = r.as_slice()
    {
        return Ok(s.iter().map(|&x| f64::from(x)).collect());
    }
    let py = obj.py();
    let converted = numpy_module(py)?
        .getattr("ascontiguousarray")?
        .call((obj,), Some(&[("dtype", "float64")].into_py_dict(py)?))?;
    let a = converted.cast::<PyArrayDyn<f64>>()?;
    let r = a.try_readonly()?;
    Ok(r.as_slice()
        .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?
        .to_vec())
}

/// An `env.render()` picture (a numpy `uint8` array of shape `(height, width, 3)`, any strides)
/// as a [`crate::Frame`]; `Err` says what was wrong with it.
pub(crate) fn read_rgb_frame(obj: &Bound<'_, PyAny>) -> Result<crate::Frame, String> {
    let py = obj.py();
    let describe = |e: PyErr| describe_py_err(py, &e);
    if obj.is_none() {
        return Err("render() returned None".into());
    }
    let array = numpy_module(py)
        .and_then(|np| np.getattr("ascontiguousarray"))
        .and_then(|f| f.call1((obj,)))
        .map_err(describe)?;
    let a = array.cast::<PyArrayDyn<u8>>().map_err(|_| {
        let dtype = array
            .getattr("dtype")
            .map(|d| d.to_string())
            .unwrap_or_else(|_| "?".into());
        format!("render() returned an array of dtype {dtype}, not uint8")
    })?;
    let r = a.try_readonly().map_err(|e| e.to_string())?;
    let shape = r.shape().to_vec();
    let (&[height, width, 3], Ok(rgb)) = (shape.as_slice(), r.as_slice()) else {
        return Err(format!(
            "render() returned an array of shape {shape:?}, not (height, width, 3)"
        ));
    };
    let side = |v: usize| u32::try_from(v).map_err(|_| format!("a picture {v} pixels wide"));
    Ok(crate::Frame {
        width: side(width)?,
        height: side(height)?,
        rgb: rgb.to_vec(),
    })
}

/// A Gymnasium space as a critic [`Space`], with the float type of a Box; `what` and `id` name
/// it in errors.
pub(crate) fn convert_space(
    py: Python<'_>,
    space: &Bound<'_, PyAny>,
    id: &str,
    what: &str,
) -> Result<(Space, Option<FloatDtype>), EnvError> {
    let fail = |message: String| EnvError::Other {
        env: id.to_string(),
        message,
    };
    let py_fail = |e: PyErr| {
        fail(format!(
            "reading its {what} space raised {}",
            describe_py_err(py, &e)
        ))
    };
    let spaces = py.import("gymnasium.spaces").map_err(|e| {
        fail(format!(
            "cannot import gymnasium.spaces: {}",
            describe_py_err(py, &e)
        ))
    })?;
    let is = |name: &str| -> Result<bool, EnvError> {
        space
            .is_instance(&spaces.getattr(name).map_err(py_fail)?)
            .map_err(py_fail)
    };
    if is("Box")? {
        let dtype: String = space
            .getattr("dtype")
            .and_then(|d| d.getattr("name"))
            .and_then(|n| n.extract())
            .map_err(py_fail)?;
        let dtype = match dtype.as_str() {
            "float32" => FloatDtype::F32,
            "float64" => FloatDtype::F64,
            other => {
                return Err(fail(format!(
                    "its {what} space is a Box of dtype {other}; critic handles Box spaces of \
                     float32 or float64, and Discrete spaces"
                )));
            }
        };
        let shape: Vec<usize> = space
            .getattr("shape")
            .and_then(|s| s.extract())
            .map_err(py_fail)?;
        let low = space
            .getattr("low")
            .and_then(|l| read_f64s(&l))
            .map_err(py_fail)?;
        let high = space
            .getattr("high")
            .and_then(|h| read_f64s(&h))
            .map_err(py_fail)?;
        return Ok((Space::Box(BoxSpace { low, high, shape }), Some(dtype)));
    }
    if is("Discrete")? {
        let n: i64 = space
            .getattr("n")
            .and_then(|n| n.extract())
            .map_err(py_fail)?;
        let start: i64 = space
            .getattr("start")
            .and_then(|s| s.extract())
            .map_err(py_fail)?;
        if start != 0 {
            return Err(fail(format!(
                "its {what} space is Discrete({n}, start={start}); critic's Discrete spaces \
                 start at 0 (wrap the env in Python to shift it)"
            )));
        }
        let n =
            usize::try_from(n).map_err(|_| fail(format!("its {what} space is Discrete({n})")))?;
        return Ok((Space::Discrete(n), None));
    }
    let described = space.repr().map(|r| r.to_string()).unwrap_or_default();
    Err(fail(format!(
        "its {what} space {described} is not supported; critic handles Box (float32 or \
         float64) and Discrete spaces"
    )))
}

/// `action` as the Python object Gymnasium's `step` takes: a numpy array of the action space's
/// dtype and shape for a Box, a Python int for a Discrete space.
pub(crate) fn action_to_py<'py>(
    py: Python<'py>,
    id: &str,
    space: &Space,
    dtype: Option<FloatDtype>,
    action: &Action,
) -> Result<Bound<'py, PyAny>, EnvError> {
    let invalid = |reason: String| EnvError::InvalidAction {
        env: id.to_string(),
        reason,
    };
    match (space, action) {
        (Space::Box(b), Action::Box(a)) => {
            if a.iter().any(|x| !x.is_finite()) {
                return Err(invalid(format!("the action {a:?} is not finite")));
            }
            let array = match dtype {
                Some(FloatDtype::F32) => {
                    let v: Vec<f32> = a.iter().map(|&x| x as f32).collect();
                    PyArray1::from_slice(py, &v).into_any()
                }
                _ => PyArray1::from_slice(py, a).into_any(),
            };
            // Multi-dimensional Box: give it the space's shape (a wrong length is left for the
            // env to report).
            if b.shape.len() > 1 && a.len() == b.flat_dim() {
                return array
                    .call_method1(
                        "reshape",
                        (PyTuple::new(py, &b.shape).map_err(|e| other(py, id, "reshape", &e))?,),
                    )
                    .map_err(|e| other(py, id, "reshaping the action", &e));
            }
            Ok(array)
        }
        (Space::Discrete(n), Action::Discrete(a)) => {
            if a >= n {
                return Err(invalid(format!(
                    "action {a} is out of range for Discrete({n})"
                )));
            }
            let Ok(a) = a.into_pyobject(py);
            Ok(a.into_any())
        }
        (space, action) => Err(invalid(format!(
            "action {action:?} does not fit the action space {}",
            space.describe()
        ))),
    }
}

/// The float-valued scalar entries of an info dict (Python and numpy floats and ints; bools,
/// arrays and anything else are skipped).
pub(crate) fn read_info(info: &Bound<'_, PyAny>) -> PyResult<Info> {
    let mut out = Info::default();
    let Ok(dict) = info.cast::<PyDict>() else {
        return Ok(out);
    };
    if dict.is_empty() {
        return Ok(out);
    }
    let numpy_scalars = numpy_scalar_types(info.py())?;
    for (key, value) in dict.iter() {
        let Ok(key) = key.cast::<PyString>() else {
            continue;
        };
        let v = if let Ok(f) = value.cast::<PyFloat>() {
            f.value()
        } else if value.is_instance_of::<PyBool>() {
            continue;
        } else if value.is_instance_of::<PyInt>() || value.is_instance(numpy_scalars.as_any())? {
            match value.extract::<f64>() {
                Ok(v) => v,
                Err(_) => continue,
            }
        } else {
            continue;
        };
        out.values.insert(key.to_str()?.to_owned(), v);
    }
    Ok(out)
}
