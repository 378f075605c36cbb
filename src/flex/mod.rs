//! Fast paths on Burn's flex CPU backend: kernels that compute exactly what Burn's own operations
//! compute (bit for bit, checked by the tests beside each), only faster. Nothing here changes
//! what is learnt; a newcomer reading the algorithm can skip this folder.
//!
//! The seam is one question, asked in [`crate::algo`]: is the network critic's built-in MLP on a
//! flex device ([`crate::PolicyNetwork`]'s and [`crate::ValueNetwork`]'s hidden `as_builtin`)?
//! Then the update takes the fused path:
//! - [`value_grad::value_loss_and_grads`]: the critic's loss and gradient, without the autodiff
//!   graph;
//! - [`policy_grad::clipped_surrogate_and_grads`] (PPO) and
//!   [`policy_grad::vanilla_pg_and_grads`] (VPG): the policy's loss and gradient;
//! - [`adam::FusedAdam`]: Adam in one pass over each parameter.
//!
//! Otherwise (another backend, a network of your own) the same update runs through Burn's
//! autodiff. The forward pass of the built-in MLPs uses [`dense`]'s fused `tanh(x W + b)` layer
//! and [`tanh::tanh`] on flex, and Burn's operations elsewhere.
//!
//! The building blocks: [`raw`] (flex's `f32` buffers), [`gemm`] (matrix products into fresh
//! buffers), [`backprop`] (an MLP's forward and backward pass by hand), [`alloc`] (allocator
//! tuning).

pub mod adam;
pub mod alloc;
pub mod backprop;
pub mod dense;
pub mod gemm;
pub mod policy_grad;
pub mod raw;
pub mod tanh;
pub mod value_grad;
