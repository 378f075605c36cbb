//! A tanh for Burn's flex backend: value and slope in one vectorised pass.
//!
//! Flex computes `tanh` element by element through scalar libm (about 2.1 ms for a
//! `[2048, 64]` tensor on the reference machine), which dominates a full-batch step of a tanh
//! MLP; even `1 - 2 / (exp(2x) + 1)` from tensor ops costs five passes, one of them flex's scalar
//! libm `exp`. Here one loop over the raw `f32` buffer computes `y = tanh(x)` and, when autodiff
//! tracks `x`, the slope `1 - y^2` that the backward pass multiplies the gradient by (one
//! multiply, as for Burn's own tanh). Where the CPU has AVX2 (chosen at run time) an intrinsics
//! kernel takes 32 values at a time; elsewhere LLVM vectorises the branch-free scalar loop. Both
//! compute the same operations in the same order, without FMA, so they give the same bits.
//!
//! The formula is `tanh(a) = m / (m + 2)` with `m = expm1(2a)`, `a = |x|` clamped at 10, and the
//! sign of `x` copied back. `expm1` is Cephes' `expf`: `2a = n ln2 + r` (Cody-Waite), a degree-5
//! polynomial for `(e^r - 1 - r) / r^2`, and `2^n (e^r - 1) + (2^n - 1)`. Checked against libm's
//! `tanhf` on every `f32` in `[0, 12]`: at most 1.8e-7 absolute and 3e-7 relative error (so tiny
//! inputs keep their value), exactly +-1 from |x| = 9.02 on (where `tanhf` is +-1 too), -0 for
//! -0, NaN for NaN.
//!
//! The derivative is never taken through the formula: with `exp` it would be `inf` once `x`
//! passes about 44 (f32 overflow), and `0 * inf` makes the gradient NaN. The slope `1 - y^2` is
//! 0 there. Other dtypes and backends use Burn's `tanh`, which has its exact derivative built in.

use std::mem::MaybeUninit;

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::{
    BalancedCheckpointing, CheckpointStrategy, NoCheckpointing,
};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::flex::FlexTensor;
use burn::backend::ops::FloatTensorOps;
use burn::backend::{
    Autodiff, DispatchAutodiffContext, DispatchKindConversion, DispatchTensor, Flex,
};
use burn::tensor::{DType, GradientCheckpointingStrategy, Tensor, TensorData};

/// Inputs are clamped to `[-CLAMP, CLAMP]`; `tanhf` is exactly +-1 from 9.0109 on.
const CLAMP: f32 = 10.0;
/// `1.5 * 2^23`: adding it rounds a float below 2^22 to an integer (in the low mantissa bits).
const ROUND_SHIFT: f32 = 12_582_912.0;
/// `ln 2` in two parts, the first with few enough bits that `n * LN2_HI` is exact.
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// The polynomial for `(e^r - 1 - r) / r^2`, highest degree first.
#[allow(clippy::excessive_precision)]
const POLY: [f32; 6] = [
    1.987_569_1e-4,
    1.398_199_9e-3,
    8.333_452e-3,
    4.166_579_6e-2,
    1.666_666_5e-1,
    5.000_000_1e-1,
];

/// `tanh(x)` for one value; branch-free so that loops over it vectorise. The AVX2 kernel
/// ([`avx2`]) computes the same operations in the same order, so both give the same bits.
#[inline(always)]
fn tanh_f32(x: f32) -> f32 {
    let a = x.abs();
    // Not `min`: the comparison is false for NaN, which so stays NaN.
    let a = if a > CLAMP { CLAMP } else { a };
    let y = a + a;
    // n = round(y / ln 2) by the shift trick; y <= 20, so n <= 29.
    let t = y * std::f32::consts::LOG2_E + ROUND_SHIFT;
    let n = t - ROUND_SHIFT;
    let ni = (t.to_bits() as i32).wrapping_sub(ROUND_SHIFT.to_bits() as i32);
    // r = y - n ln 2 in two parts (n * LN2_HI is exact), |r| <= ln(2) / 2.
    let r = y - n * LN2_HI - n * LN2_LO;
    let mut p = POLY[0];
    for c in &POLY[1..] {
        p = p * r + c;
    }
    let expm1_r = p * r * r + r;
    let two_n = f32::from_bits((ni.wrapping_add(127) as u32).wrapping_shl(23));
    let m = expm1_r * two_n + (two_n - 1.0);
    (m / (m + 2.0)).copysign(x)
}

/// `v <- tanh(v)`.
fn tanh_loop(v: &mut [f32]) {
    for v in v.iter_mut() {
        *v = tanh_f32(*v);
    }
}

/// `v <- tanh(v)`, `slope <- 1 - tanh(v)^2`.
fn tanh_slope_loop(v: &mut [f32], slope: &mut [MaybeUninit<f32>]) {
    for (v, s) in v.iter_mut().zip(slope.iter_mut()) {
        let y = tanh_f32(*v);
        *v = y;
        s.write(1.0 - y * y);
    }
}

/// The kernel on 8 lanes, four vectors at a time.
///
/// Written with intrinsics rather than left to LLVM's vectoriser: the formula is a chain of
/// about thirty dependent operations, and a Zen 1 core keeps too few 256-bit operations in
/// flight to overlap the chains of successive vectors by itself (`[2048, 64]` took 0.28 ms).
/// Here four vectors go through each stage together, and an empty `asm!` that takes the four
/// values in registers after each stage keeps LLVM's scheduler from putting the chains back
/// one after the other: a value step's two `[2048, 64]` passes went from 0.59 ms to 0.35 ms on
/// the reference machine (README, Performance).
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;
    use std::mem::MaybeUninit;

    use super::{CLAMP, LN2_HI, LN2_LO, POLY, ROUND_SHIFT, tanh_f32};

    /// Vectors in flight.
    const U: usize = 4;

    /// Makes each value exist in a register here, so that the stages before and after this
    /// point are not reordered across it for the four vectors. Emits no instruction.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn stage(v: &mut [__m256; U]) {
        for x in v.iter_mut() {
            // SAFETY: an empty template; it reads and writes only the register it is given.
            unsafe {
                std::arch::asm!(
                    "/* {0} */",
                    inout(ymm_reg) * x,
                    options(pure, nomem, nostack)
                )
            };
        }
    }

    /// [`tanh_f32`] of the 32 values in `x`, operation for operation.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn tanh_x4(x: [__m256; U]) -> [__m256; U] {
        let sign = _mm256_set1_ps(-0.0);
        // min(CLAMP, a) returns its second operand, a, when a is NaN, like `tanh_f32`.
        let mut a = x.map(|x| _mm256_min_ps(_mm256_set1_ps(CLAMP), _mm256_andnot_ps(sign, x)));
        stage(&mut a);
        let y = a.map(|a| _mm256_add_ps(a, a));
        let shift = _mm256_set1_ps(ROUND_SHIFT);
        let log2e = _mm256_set1_ps(std::f32::consts::LOG2_E);
        let mut t = y.map(|y| _mm256_add_ps(_mm256_mul_ps(y, log2e), shift));
        stage(&mut t);
        let (hi, lo) = (_mm256_set1_ps(LN2_HI), _mm256_set1_ps(LN2_LO));
        let mut r = [_mm256_setzero_ps(); U];
        for u in 0..U {
            let n = _mm256_sub_ps(t[u], shift);
            r[u] = _mm256_sub_ps(
                _mm256_sub_ps(y[u], _mm256_mul_ps(n, hi)),
                _mm256_mul_ps(n, lo),
            );
        }
        stage(&mut r);
        let mut p = [_mm256_set1_ps(POLY[0]); U];
        for c in &POLY[1..] {
            let c = _mm256_set1_ps(*c);
            for u in 0..U {
                p[u] = _mm256_add_ps(_mm256_mul_ps(p[u], r[u]), c);
            }
            stage(&mut p);
        }
        // (bits(t) - bits(ROUND_SHIFT) + 127) << 23, in wrapping integer arithmetic.
        let bias = _mm256_set1_epi32(ROUND_SHIFT.to_bits() as i32 - 127);
        let one = _mm256_set1_ps(1.0);
        let mut m = [_mm256_setzero_ps(); U];
        for u in 0..U {
            let expm1_r = _mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(p[u], r[u]), r[u]), r[u]);
            let ni = _mm256_sub_epi32(_mm256_castps_si256(t[u]), bias);
            let two_n = _mm256_castsi256_ps(_mm256_slli_epi32(ni, 23));
            m[u] = _mm256_add_ps(_mm256_mul_ps(expm1_r, two_n), _mm256_sub_ps(two_n, one));
        }
        stage(&mut m);
        let two = _mm256_set1_ps(2.0);
        let mut out = [_mm256_setzero_ps(); U];
        for u in 0..U {
            let q = _mm256_div_ps(m[u], _mm256_add_ps(m[u], two));
            out[u] = _mm256_or_ps(_mm256_andnot_ps(sign, q), _mm256_and_ps(sign, x[u]));
        }
        out
    }

    /// `v <- tanh(v)`, and `slope <- 1 - tanh(v)^2` when given (as long as `v`).
    #[target_feature(enable = "avx2")]
    pub(super) fn tanh_in_place(v: &mut [f32], mut slope: Option<&mut [MaybeUninit<f32>]>) {
        const W: usize = 8 * U;
        let whole = v.len() / W * W;
        for start in (0..whole).step_by(W) {
            let chunk = &mut v[start..start + W];
            let ptr = chunk.as_mut_ptr();
            // SAFETY: `chunk` holds W = 8 U values.
            let x: [__m256; U] =
                std::array::from_fn(|u| unsafe { _mm256_loadu_ps(ptr.add(8 * u)) });
            let y = tanh_x4(x);
            for (u, y) in y.iter().enumerate() {
                // SAFETY: as above.
                unsafe { _mm256_storeu_ps(ptr.add(8 * u), *y) };
            }
            if let Some(slope) = slope.as_deref_mut() {
                let one = _mm256_set1_ps(1.0);
                let out = slope[start..start + W].as_mut_ptr().cast::<f32>();
                for (u, y) in y.iter().enumerate() {
                    // SAFETY: `slope` is as long as `v`; MaybeUninit<f32> is laid out as f32.
                    unsafe {
                        _mm256_storeu_ps(out.add(8 * u), _mm256_sub_ps(one, _mm256_mul_ps(*y, *y)))
                    };
                }
            }
        }
        for (i, v) in v.iter_mut().enumerate().skip(whole) {
            let y = tanh_f32(*v);
            *v = y;
            if let Some(slope) = slope.as_deref_mut() {
                slope[i].write(1.0 - y * y);
            }
        }
    }
}

/// `v <- tanh(v)`, with the AVX2 kernel where the CPU has it.
fn tanh_in_place(v: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { avx2::tanh_in_place(v, None) };
    }
    tanh_loop(v)
}

/// `v <- tanh(v)` with the AVX2 kernel where the CPU has it; returns the slopes.
fn tanh_slope_in_place(v: &mut [f32]) -> Vec<f32> {
    let mut slope = Vec::with_capacity(v.len());
    tanh_slope_into(v, &mut slope.spare_capacity_mut()[..v.len()]);
    // SAFETY: `tanh_slope_into` wrote all v.len() slopes.
    unsafe { slope.set_len(v.len()) };
    slope
}

/// `v <- tanh(v)`, `spare <- 1 - tanh(v)^2` (as long as `v`), with the AVX2 kernel where the
/// CPU has it.
fn tanh_slope_into(v: &mut [f32], spare: &mut [MaybeUninit<f32>]) {
    #[cfg(target_arch = "x86_64")]
    let vectorised = std::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    let vectorised = false;
    if vectorised {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX2.
        unsafe {
            avx2::tanh_in_place(v, Some(spare))
        };
    } else {
        tanh_slope_loop(v, spare);
    }
}

/// `z <- tanh(z + bias)` for `z` a row-major `[rows, bias.len()]` buffer, and the slopes
/// `1 - tanh^2` if `with_slope`: the bias add and the tanh in one sweep (row blocks that stay
/// in the L1 cache between the two), with the same operations as an add followed by [`tanh`].
pub(super) fn bias_tanh_in_place(
    z: &mut [f32],
    bias: &[f32],
    with_slope: bool,
) -> Option<Vec<f32>> {
    let width = bias.len();
    let mut slope = with_slope.then(|| Vec::<f32>::with_capacity(z.len()));
    // Rows per block: about 4096 values.
    let rows = (4096 / width.max(1)).max(1);
    for (b, block) in z.chunks_mut(rows * width).enumerate() {
        for row in block.chunks_exact_mut(width) {
            for (z, b) in row.iter_mut().zip(bias) {
                *z += *b;
            }
        }
        match &mut slope {
            None => tanh_in_place(block),
            Some(slope) => {
                let start = b * rows * width;
                let spare = &mut slope.spare_capacity_mut()[..block.len()];
                tanh_slope_into(block, spare);
                // SAFETY: `tanh_slope_into` wrote the block's slopes after the `start` before.
                unsafe { slope.set_len(start + block.len()) };
            }
        }
    }
    slope
}

/// `tanh(x)`, and `1 - tanh(x)^2` if `with_slope`, of an `f32` flex tensor. Writes over `x`'s
/// buffer when `x` has it to itself, else over a contiguous copy.
fn forward(x: FlexTensor, with_slope: bool) -> (FlexTensor, Option<FlexTensor>) {
    let layout = x.layout();
    let n = layout.num_elements();
    let mut y = if x.is_unique() && layout.is_contiguous() && layout.start_offset() == 0 {
        x
    } else {
        FlexTensor::from_data(x.into_data())
    };
    let shape = y.layout().shape().clone();
    let values = &mut y.storage_mut::<f32>()[..n];
    if !with_slope {
        tanh_in_place(values);
        return (y, None);
    }
    let slope = tanh_slope_in_place(values);
    (
        y,
        Some(FlexTensor::from_data(TensorData::new(slope, shape))),
    )
}

/// The backward step: the output's gradient times the slope kept from the forward pass.
#[derive(Debug)]
struct TanhBackward;

impl Backward<Flex, 1> for TanhBackward {
    type State = FlexTensor;

    fn backward(self, ops: Ops<FlexTensor, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let slope = ops.state;
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| {
            Flex::float_mul(grad, slope)
        });
    }
}

/// tanh of a flex tensor on an autodiff device with checkpoint strategy `C`.
fn tracked<C: CheckpointStrategy, const D: usize>(x: DispatchTensor) -> Tensor<D>
where
    DispatchTensor: DispatchKindConversion<Autodiff<Flex, C>>,
{
    let x = <DispatchTensor as DispatchKindConversion<Autodiff<Flex, C>>>::try_into_backend(x)
        .expect("an autodiff flex float tensor")
        .float();
    let (x, node) = x.into_parts();
    let y = match TanhBackward.prepare::<C>([node]).compute_bound().stateful() {
        OpsKind::Tracked(prep) => {
            let (y, slope) = forward(x, true);
            prep.finish(slope.expect("slope"), y)
        }
        OpsKind::UnTracked(prep) => prep.finish(forward(x, false).0),
    };
    Tensor::from_primitive::<Autodiff<Flex, C>>(y)
}

/// Hyperbolic tangent, elementwise, differentiable.
///
/// # Shapes
/// Any; the output has the input's shape.
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    // The one-pass kernel is for flex's f32 tensors; GPU backends and ndarray have a fast tanh
    // with its exact derivative built in.
    if !crate::device::DeviceSpec::is_flex(&x.device()) || x.dtype() != DType::F32 {
        return x.tanh();
    }
    let x = x.into_dispatch();
    match x.autodiff {
        DispatchAutodiffContext::Disabled => {
            Tensor::from_primitive::<Flex>(forward(super::raw::from_dispatch(x), false).0)
        }
        DispatchAutodiffContext::Enabled(GradientCheckpointingStrategy::Disabled) => {
            tracked::<NoCheckpointing, D>(x)
        }
        DispatchAutodiffContext::Enabled(GradientCheckpointingStrategy::Balanced) => {
            tracked::<BalancedCheckpointing, D>(x)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    #[test]
    fn matches_libm_tanh_within_float_precision() {
        let xs: Vec<f32> = (-2000..=2000)
            .map(|i| i as f32 * 0.006)
            .chain([-100.0, 100.0, 1e-6, -1e-7, 0.0])
            .collect();
        let n = xs.len();
        let t = Tensor::<1>::from_data(TensorData::new(xs.clone(), [n]), &Device::flex());
        let ys = crate::tensor::to_f32s(tanh(t));
        for (x, y) in xs.iter().zip(ys) {
            assert!(
                (y - x.tanh()).abs() <= 2.5e-7,
                "tanh({x}) = {y}, libm {}",
                x.tanh()
            );
        }
    }

    /// A sweep of the whole positive f32 range up to 12 (every 61st value), then tanh's
    /// oddness, against libm: the tests above only sample it.
    #[test]
    fn kernel_matches_libm_tanh_across_the_f32_range() {
        let end = 12.0f32.to_bits();
        for bits in (0..=end).step_by(61).chain([end, 9.0f32.to_bits()]) {
            let x = f32::from_bits(bits);
            let (y, want) = (tanh_f32(x), x.tanh());
            assert!((y - want).abs() <= 2.5e-7, "tanh({x}) = {y}, libm {want}");
            assert!(
                (y - want).abs() <= 3.5e-7 * want.abs(),
                "tanh({x}) = {y}, libm {want}: relative error"
            );
            assert_eq!(tanh_f32(-x).to_bits(), (-y).to_bits(), "tanh(-{x})");
        }
    }

    #[test]
    fn exactly_one_from_the_clamp_on_nan_stays_nan() {
        let xs = [
            -f32::INFINITY,
            -1e30,
            -60.0,
            -CLAMP,
            -9.02,
            9.02,
            CLAMP,
            CLAMP.next_up(),
            45.0,
            f32::MAX,
            f32::INFINITY,
            f32::NAN,
            -0.0,
        ];
        let device = Device::flex().autodiff();
        let x = Tensor::<1>::from_data(TensorData::new(xs.to_vec(), [xs.len()]), &device)
            .require_grad();
        let y = tanh(x.clone());
        let grads = y.clone().sum().backward();
        let y = crate::tensor::to_f32s(y);
        let g = crate::tensor::to_f32s(x.grad(&grads).expect("gradient"));
        for i in 0..xs.len() - 2 {
            assert_eq!(y[i], xs[i].signum(), "tanh({})", xs[i]);
            assert_eq!(y[i], xs[i].tanh(), "libm tanh({})", xs[i]);
            assert_eq!(g[i], 0.0, "d tanh({})", xs[i]);
        }
        let nan = xs.len() - 2;
        assert!(
            y[nan].is_nan() && g[nan].is_nan(),
            "tanh(NaN) = {}, slope {}",
            y[nan],
            g[nan]
        );
        assert_eq!(y[nan + 1].to_bits(), (-0.0f32).to_bits(), "tanh(-0)");
        assert_eq!(g[nan + 1], 1.0);
        // Without autodiff too (the in-place path).
        let t = Tensor::<1>::from_data(TensorData::new(xs.to_vec(), [xs.len()]), &Device::flex());
        let y2 = crate::tensor::to_f32s(tanh(t));
        assert!(y2[nan].is_nan());
        for i in (0..xs.len()).filter(|i| *i != nan) {
            assert_eq!(y2[i].to_bits(), y[i].to_bits());
        }
    }

    /// The AVX2 kernel and the portable loop give the same bits (no FMA, same operations),
    /// values and slopes, so a run repeats on any x86-64 machine: a sweep with the special
    /// values, on a length that leaves a remainder after the kernel's 32-value blocks.
    #[test]
    fn vector_widths_agree_bit_for_bit() {
        let xs: Vec<f32> = (0..300_001)
            .map(|i| (i as f32 - 150_000.0) * 8e-5)
            .chain([
                f32::NAN,
                -f32::NAN,
                f32::INFINITY,
                -f32::INFINITY,
                1e-40,
                -0.0,
                0.0,
            ])
            .chain([CLAMP, -CLAMP, 9.02, 44.5, 50.0, f32::MAX, f32::MIN])
            .collect();
        let mut portable = xs.clone();
        let mut slope = vec![MaybeUninit::uninit(); xs.len()];
        tanh_slope_loop(&mut portable, &mut slope);
        let mut fast = xs.clone();
        let fast_slope = tanh_slope_in_place(&mut fast);
        let mut fast_y_only = xs.clone();
        tanh_in_place(&mut fast_y_only);
        for i in 0..xs.len() {
            // SAFETY: tanh_slope_loop wrote every slope.
            let s = unsafe { slope[i].assume_init() };
            assert_eq!(portable[i].to_bits(), fast[i].to_bits(), "tanh({})", xs[i]);
            assert_eq!(
                portable[i].to_bits(),
                fast_y_only[i].to_bits(),
                "tanh({})",
                xs[i]
            );
            assert_eq!(s.to_bits(), fast_slope[i].to_bits(), "slope at {}", xs[i]);
        }
    }

    /// The path the networks take: tanh of a layer's pre-activation (not a leaf tensor), with
    /// pre-activations far beyond exp's f32 range.
    #[test]
    fn gradient_through_a_network_is_finite_and_exact_at_large_pre_activations() {
        use burn::module::Param;
        use burn::nn::Linear;
        let device = Device::flex().autodiff();
        // One input, five units: pre-activations w * 1 + b = -60, -45, 0.3, 45, 60.
        let w = [-60.0f32, -45.0, 0.3, 45.0, 60.0];
        let layer = Linear {
            weight: Param::from_tensor(Tensor::<2>::from_data(
                TensorData::new(w.to_vec(), [1, 5]),
                &device,
            )),
            bias: Some(Param::from_tensor(Tensor::<1>::zeros([5], &device))),
        };
        let x = Tensor::<2>::from_data(TensorData::new(vec![1.0f32], [1, 1]), &device);
        let pre = layer.forward(x);
        assert!(pre.is_tracked() && !pre.is_require_grad());
        let grads = tanh(pre).sum().backward();
        let g = crate::tensor::to_f32s(layer.weight.val().grad(&grads).expect("gradient"));
        for (w, g) in w.iter().zip(g) {
            let want = 1.0 - w.tanh().powi(2);
            assert!(g.is_finite(), "d tanh({w}) is {g}");
            assert!((g - want).abs() < 1e-6, "d tanh({w}) = {g}, want {want}");
        }
    }

    #[test]
    fn gradient_is_one_minus_tanh_squared() {
        let device = Device::flex().autodiff();
        let xs = vec![-3.0f32, -0.5, 0.0, 0.25, 2.0];
        let x = Tensor::<1>::from_data(TensorData::new(xs.clone(), [5]), &device).require_grad();
        let grads = tanh(x.clone()).sum().backward();
        let g = crate::tensor::to_f32s(x.grad(&grads).expect("gradient"));
        for (x, g) in xs.iter().zip(g) {
            let want = 1.0 - x.tanh().powi(2);
            assert!((g - want).abs() < 1e-6, "d tanh({x}) = {g}, want {want}");
        }
    }
}
