//! Array conversion and thread helpers.

use numpy::ndarray::{Array2, ArrayView2};
use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A float64 2-D array read in place when possible (float32 and
/// non-contiguous inputs are converted once).
pub enum Matrix<'py> {
    F64(PyReadonlyArray2<'py, f64>),
    Owned(Array2<f64>),
}

impl Matrix<'_> {
    pub fn view(&self) -> ArrayView2<'_, f64> {
        match self {
            Matrix::F64(a) => a.as_array(),
            Matrix::Owned(a) => a.view(),
        }
    }
}

/// Extracts an `(N, cols)` float array named `name`.
pub fn matrix<'py>(obj: &Bound<'py, PyAny>, name: &str, cols: usize) -> PyResult<Matrix<'py>> {
    let m = if let Ok(a) = obj.extract::<PyReadonlyArray2<'py, f64>>() {
        Matrix::F64(a)
    } else if let Ok(a) = obj.extract::<PyReadonlyArray2<'py, f32>>() {
        Matrix::Owned(a.as_array().mapv(f64::from))
    } else {
        return Err(PyValueError::new_err(format!(
            "{name} must be a 2-D float64 or float32 numpy array of shape (N, {cols})"
        )));
    };
    let shape = m.view().dim();
    if shape.1 != cols {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape (N, {cols}), got ({}, {})",
            shape.0, shape.1
        )));
    }
    Ok(m)
}

/// Extracts an `(N,)` float array.
pub fn vector<'py>(obj: &Bound<'py, PyAny>, name: &str, n: usize) -> PyResult<Vec<f64>> {
    let v: Vec<f64> = if let Ok(a) = obj.extract::<PyReadonlyArray1<'py, f64>>() {
        a.as_array().to_vec()
    } else if let Ok(a) = obj.extract::<PyReadonlyArray1<'py, f32>>() {
        a.as_array().iter().map(|&x| x as f64).collect()
    } else {
        return Err(PyValueError::new_err(format!(
            "{name} must be a 1-D float64 or float32 numpy array"
        )));
    };
    if v.len() != n {
        return Err(PyValueError::new_err(format!(
            "{name} must have length {n}, got {}",
            v.len()
        )));
    }
    Ok(v)
}

/// A row as a fixed array.
pub fn row<const N: usize>(m: &ArrayView2<'_, f64>, i: usize) -> [f64; N] {
    std::array::from_fn(|k| m[[i, k]])
}

/// Number of worker threads: `threads`, or all available cores.
pub fn thread_count(threads: Option<usize>, n: usize) -> usize {
    let t = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |c| c.get()));
    t.clamp(1, n.max(1))
}

/// Runs `work(range, out_chunk)` over `n` items on `threads` threads; `out`
/// holds `width` values per item.
pub fn parallel<T: Send>(
    n: usize,
    width: usize,
    threads: usize,
    out: &mut [T],
    work: impl Fn(std::ops::Range<usize>, &mut [T]) + Sync,
) {
    if threads <= 1 {
        return work(0..n, out);
    }
    let per = n.div_ceil(threads).max(1);
    std::thread::scope(|s| {
        for (k, chunk) in out.chunks_mut(per * width).enumerate() {
            let start = k * per;
            let end = (start + per).min(n);
            let work = &work;
            s.spawn(move || work(start..end, chunk));
        }
    });
}
