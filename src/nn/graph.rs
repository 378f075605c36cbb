//! Keeping Burn's autodiff graph from growing when no `backward()` runs.
//!
//! Burn 0.22's autodiff backend registers a node in a process-wide graph for every operation
//! on a tracked tensor, and also for every parameter that becomes tracked again: an optimizer
//! step lifts each updated parameter back with `Tensor::from_inner(..).require_grad()`, which
//! registers a root node (a small graph of its own: its server's maps, the locator's entries).
//! Burn frees nodes no tensor holds only inside `backward()` (its graph's own nodes, then a
//! sweep of every other graph). critic's flex fast path computes every gradient without
//! autodiff (`backprop`, `value_grad`, `policy_grad`), so no `backward()` ever ran: every
//! optimizer step left one dead root per parameter in the graph, and every forward pass on the
//! tracked networks left its nodes and saved activations. That was the memory that grew with
//! every iteration (about 11 MB per PPO iteration of 320 minibatches, 2 to 3 MB per VPG one).
//!
//! The cure has two parts: forward passes that need no gradient run on the networks'
//! `valid()` form (no graph at all), and [`release_graph`], once per iteration, runs a
//! `backward()` of one element, which makes Burn sweep away the roots of parameters that were
//! replaced. It changes no value a run computes.

use burn::tensor::{Device, Tensor, TensorData};

/// Frees the nodes of Burn's autodiff graph that no live tensor holds (the roots the
/// optimizer's steps left behind), by running a `backward()` of a one-element tracked tensor
/// on the autodiff form of `device`; a no-op where `device` has no autodiff form to sweep.
///
/// Call it between updates, where the trainer does (once per iteration): the sweep frees a
/// node only once nothing refers to it, so a graph still in use is left alone.
pub fn release_graph(device: &Device) {
    let device = device.clone().autodiff();
    let one = Tensor::<1>::from_data(TensorData::new(vec![0.0f32], [1]), &device).require_grad();
    drop(one.sum().backward());
}
