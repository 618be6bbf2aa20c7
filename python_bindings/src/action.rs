//! Actions from Python: numpy arrays (any real dtype) or sequences of
//! numbers, checked for shape and type before they reach the env (which
//! checks finiteness and the `[-1, 1]` bounds).

use numpy::prelude::*;
use numpy::{PyArrayDyn, PyUntypedArray};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        s => format!(
            "({})",
            s.iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Reads a real-valued numpy array of exactly `want` shape as row-major f64.
fn from_array(arr: &Bound<'_, PyUntypedArray>, want: &[usize]) -> PyResult<Vec<f64>> {
    if arr.shape() != want {
        return Err(PyValueError::new_err(format!(
            "action has shape {}, expected {}",
            shape_str(arr.shape()),
            shape_str(want)
        )));
    }
    let kind = arr.dtype().kind();
    if let Ok(a) = arr.cast::<PyArrayDyn<f32>>() {
        return Ok(a
            .readonly()
            .as_array()
            .iter()
            .map(|&x| f64::from(x))
            .collect());
    }
    if let Ok(a) = arr.cast::<PyArrayDyn<f64>>() {
        return Ok(a.readonly().as_array().iter().copied().collect());
    }
    match kind {
        b'f' | b'i' | b'u' => {
            // float16, ints, long double, non-native byte order: let numpy convert.
            let conv = arr.call_method1("astype", ("float64",))?;
            let a = conv.cast::<PyArrayDyn<f64>>()?;
            Ok(a.readonly().as_array().iter().copied().collect())
        }
        _ => Err(PyTypeError::new_err(format!(
            "action has dtype {}, expected a real number dtype (e.g. float32)",
            arr.dtype()
        ))),
    }
}

/// One action of `dim` components.
pub fn extract_action(obj: &Bound<'_, PyAny>, dim: usize) -> PyResult<Vec<f64>> {
    if let Ok(arr) = obj.cast::<PyUntypedArray>() {
        return from_array(arr, &[dim]);
    }
    let v = extract_numbers(obj, "action")?;
    if v.len() != dim {
        return Err(PyValueError::new_err(format!(
            "action has {} components, expected {dim}",
            v.len()
        )));
    }
    Ok(v)
}

/// A batch of `n` actions of `dim` components (`(n, dim)`), row-major.
pub fn extract_batch(obj: &Bound<'_, PyAny>, n: usize, dim: usize) -> PyResult<Vec<f64>> {
    if let Ok(arr) = obj.cast::<PyUntypedArray>() {
        return from_array(arr, &[n, dim]);
    }
    let rows = sequence_items(obj, "actions")?;
    if rows.len() != n {
        return Err(PyValueError::new_err(format!(
            "actions has {} rows, expected num_envs = {n}",
            rows.len()
        )));
    }
    let mut out = Vec::with_capacity(n * dim);
    for (i, row) in rows.iter().enumerate() {
        let v = extract_numbers(row, &format!("actions[{i}]"))?;
        if v.len() != dim {
            return Err(PyValueError::new_err(format!(
                "actions[{i}] has {} components, expected {dim}",
                v.len()
            )));
        }
        out.extend(v);
    }
    Ok(out)
}

fn sequence_items<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Vec<Bound<'py, PyAny>>> {
    if obj.is_instance_of::<pyo3::types::PyString>() || obj.is_instance_of::<pyo3::types::PyBytes>()
    {
        return Err(type_error(obj, what));
    }
    let seq = obj
        .cast::<pyo3::types::PySequence>()
        .map_err(|_| type_error(obj, what))?;
    let len = seq.len()?;
    (0..len).map(|i| seq.get_item(i)).collect()
}

fn type_error(obj: &Bound<'_, PyAny>, what: &str) -> PyErr {
    let ty = obj
        .get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into());
    PyTypeError::new_err(format!(
        "{what} must be a numpy array or a sequence of numbers, got {ty}"
    ))
}

/// A flat sequence of real numbers (no bools, no strings); `what` names the
/// argument in error messages.
pub fn extract_numbers(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f64>> {
    if let Ok(arr) = obj.cast::<PyUntypedArray>() {
        let shape = arr.shape().to_vec();
        if shape.len() != 1 {
            return Err(PyValueError::new_err(format!(
                "{what}: expected a 1-d array, got shape {}",
                shape_str(&shape)
            )));
        }
        return from_array(arr, &shape);
    }
    let items = sequence_items(obj, what)?;
    items
        .iter()
        .enumerate()
        .map(|(i, x)| {
            if x.is_instance_of::<pyo3::types::PyBool>() {
                return Err(PyTypeError::new_err(format!(
                    "{what}: component {i} is a bool, expected a real number"
                )));
            }
            x.extract::<f64>().map_err(|_| {
                PyTypeError::new_err(format!("{what}: component {i} is not a real number"))
            })
        })
        .collect()
}
