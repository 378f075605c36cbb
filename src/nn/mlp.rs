use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;

use super::init::orthogonal;

/// A linear layer with orthogonal weights times `gain` and zero biases.
pub(crate) fn orthogonal_linear<R: Rng + ?Sized>(
    d_in: usize,
    d_out: usize,
    gain: f64,
    rng: &mut R,
    device: &Device,
) -> Linear {
    // Burn stores weights as [d_in, d_out]; PyTorch as [d_out, d_in]. Draw PyTorch's layout
    // and transpose, so that a layer has the same distribution as in the paper's code.
    let w = orthogonal(d_out, d_in, gain, rng);
    let mut wt = vec![0.0f32; d_in * d_out];
    for o in 0..d_out {
        for i in 0..d_in {
            wt[i * d_out + o] = w[o * d_in + i];
        }
    }
    let weight = Tensor::<2>::from_data(TensorData::new(wt, [d_in, d_out]), device);
    let bias = Tensor::<1>::zeros([d_out], device);
    Linear {
        weight: Param::from_tensor(weight),
        bias: Some(Param::from_tensor(bias)),
    }
}

/// Hidden layers of tanh units: `x -> tanh(W_1 x + b_1) -> ... -> tanh(W_k h + b_k)`.
#[derive(Module, Debug)]
pub struct Mlp {
    /// The hidden layers, in order.
    pub layers: Vec<Linear>,
}

impl Mlp {
    /// Hidden layers of the given widths on top of `d_in` inputs, gain sqrt(2).
    pub fn new<R: Rng + ?Sized>(
        d_in: usize,
        hidden: &[usize],
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let mut layers = Vec::with_capacity(hidden.len());
        let mut d = d_in;
        for &h in hidden {
            layers.push(orthogonal_linear(d, h, 2.0f64.sqrt(), rng, device));
            d = h;
        }
        Self { layers }
    }

    /// Width of the last hidden layer (`d_in` when there are none).
    pub fn d_out(&self, d_in: usize) -> usize {
        self.layers.last().map_or(d_in, |l| l.weight.dims()[1])
    }

    /// # Shapes
    /// `[batch, d_in] -> [batch, d_out]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.layers
            .iter()
            .fold(x, |h, layer| crate::flex::dense::linear_tanh(layer, h))
    }
}
