//! Conversion between env data (`f64` rows) and tensors: the one place it happens.

use burn::tensor::{Device, Tensor, TensorData};

/// A `[rows.len() / dim, dim]` tensor of `f32` from row-major `f64` values (observations).
///
/// # Panics
/// If `rows.len()` is not a multiple of `dim`.
pub fn rows_to_tensor(rows: &[f64], dim: usize, device: &Device) -> Tensor<2> {
    assert!(
        dim > 0 && rows.len().is_multiple_of(dim),
        "rows do not have {dim} values each"
    );
    let values: Vec<f32> = rows.iter().map(|x| *x as f32).collect();
    Tensor::from_data(TensorData::new(values, [rows.len() / dim, dim]), device)
}

/// A tensor's values as `f32`s, row-major.
pub fn to_f32s<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32 tensor data")
}

/// A vector's values as `f64`s.
pub fn to_f64s(t: Tensor<1>) -> Vec<f64> {
    to_f32s(t).into_iter().map(f64::from).collect()
}
