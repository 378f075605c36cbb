//! The five tasks' definitions, transcribed from Gymnasium 1.2.3's
//! `gymnasium/envs/mujoco/{hopper,walker2d,half_cheetah,ant,humanoid}_v5.py` with their default
//! arguments, in the same order of floating-point operations.

use std::collections::BTreeMap;
use std::sync::Arc;

use mujoco_rs::prelude::{MjData, MjModel};

type Data = MjData<Arc<MjModel>>;

/// One of Gymnasium's MuJoCo locomotion tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Task {
    /// `Hopper-v5`: a one-legged hopper; 11 observations, 3 actions.
    Hopper,
    /// `Walker2d-v5`: a planar biped; 17 observations, 6 actions.
    Walker2d,
    /// `HalfCheetah-v5`: a planar runner that never falls; 17 observations, 6 actions.
    HalfCheetah,
    /// `Ant-v5`: a quadruped; 105 observations (contact forces included), 8 actions.
    Ant,
    /// `Humanoid-v5`: a 3D humanoid; 348 observations, 17 actions.
    Humanoid,
}

/// What a step's physics gave: reward, termination and the info values.
pub(super) struct Outcome {
    pub reward: f64,
    pub terminated: bool,
    pub info: BTreeMap<String, f64>,
}

/// numpy's sum of a contiguous float64 array: `0 + pairwise_sum(a)`, with 8 accumulators for
/// blocks of up to 128 values (numpy's `pairwise_sum`), so sums match numpy bit for bit.
pub(crate) fn numpy_sum(a: &[f64]) -> f64 {
    0.0 + pairwise_sum(a)
}

fn pairwise_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        let mut res = 0.0;
        for x in a {
            res += x;
        }
        res
    } else if n <= 128 {
        let mut r = [a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]];
        let mut i = 8;
        while i < n - n % 8 {
            for j in 0..8 {
                r[j] += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        while i < n {
            res += a[i];
            i += 1;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise_sum(&a[..n2]) + pairwise_sum(&a[n2..])
    }
}

fn sum_of_squares(a: impl IntoIterator<Item = f64>) -> f64 {
    let squares: Vec<f64> = a.into_iter().map(|x| x * x).collect();
    numpy_sum(&squares)
}

fn info(pairs: &[(&str, f64)]) -> BTreeMap<String, f64> {
    pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect()
}

/// Whether `lo < x < hi` (Gymnasium's healthy ranges are open intervals but for Ant's).
fn inside(x: f64, (lo, hi): (f64, f64)) -> bool {
    lo < x && x < hi
}

impl Task {
    /// Every task.
    pub const ALL: [Task; 5] = [
        Task::Hopper,
        Task::Walker2d,
        Task::HalfCheetah,
        Task::Ant,
        Task::Humanoid,
    ];

    /// The task of Gymnasium's id `id`.
    pub fn from_id(id: &str) -> Option<Self> {
        Some(match id {
            "Hopper-v5" => Task::Hopper,
            "Walker2d-v5" => Task::Walker2d,
            "HalfCheetah-v5" => Task::HalfCheetah,
            "Ant-v5" => Task::Ant,
            "Humanoid-v5" => Task::Humanoid,
            _ => return None,
        })
    }

    /// Gymnasium's id.
    pub fn id(self) -> &'static str {
        match self {
            Task::Hopper => "Hopper-v5",
            Task::Walker2d => "Walker2d-v5",
            Task::HalfCheetah => "HalfCheetah-v5",
            Task::Ant => "Ant-v5",
            Task::Humanoid => "Humanoid-v5",
        }
    }

    /// The model file in Gymnasium's `envs/mujoco/assets`.
    pub fn xml_file(self) -> &'static str {
        match self {
            Task::Hopper => "hopper.xml",
            Task::Walker2d => "walker2d_v5.xml",
            Task::HalfCheetah => "half_cheetah.xml",
            Task::Ant => "ant.xml",
            Task::Humanoid => "humanoid.xml",
        }
    }

    /// MuJoCo steps per env step.
    pub fn frame_skip(self) -> usize {
        match self {
            Task::Hopper | Task::Walker2d => 4,
            Task::HalfCheetah | Task::Ant | Task::Humanoid => 5,
        }
    }

    /// The half-width of the uniform position noise at reset (and the velocity noise's scale).
    pub fn reset_noise_scale(self) -> f64 {
        match self {
            Task::Hopper | Task::Walker2d => 5e-3,
            Task::HalfCheetah | Task::Ant => 0.1,
            Task::Humanoid => 1e-2,
        }
    }

    /// Whether the velocity noise at reset is `scale * N(0, 1)` (else uniform like positions).
    pub(super) fn normal_velocity_noise(self) -> bool {
        matches!(self, Task::HalfCheetah | Task::Ant)
    }

    /// The position whose change is the forward velocity: `qpos[0]` for the planar tasks,
    /// the torso's `xpos[:2]` for Ant, the mass centre's `(x, y)` for Humanoid.
    pub(super) fn position(self, data: &Data) -> [f64; 2] {
        match self {
            Task::Hopper | Task::Walker2d | Task::HalfCheetah => [data.qpos()[0], 0.0],
            Task::Ant => {
                let p = data.xpos()[1];
                [p[0], p[1]]
            }
            Task::Humanoid => mass_center(data),
        }
    }

    /// Gymnasium's `_get_obs`.
    pub(super) fn observation(self, data: &Data) -> Vec<f64> {
        let (qpos, qvel) = (data.qpos(), data.qvel());
        match self {
            Task::Hopper | Task::Walker2d => qpos[1..]
                .iter()
                .copied()
                .chain(qvel.iter().map(|v| v.clamp(-10.0, 10.0)))
                .collect(),
            Task::HalfCheetah => qpos[1..].iter().chain(qvel).copied().collect(),
            Task::Ant => qpos[2..]
                .iter()
                .chain(qvel)
                .copied()
                .chain(
                    data.cfrc_ext()[1..]
                        .iter()
                        .flatten()
                        .map(|f| f.clamp(-1.0, 1.0)),
                )
                .collect(),
            Task::Humanoid => qpos[2..]
                .iter()
                .chain(qvel)
                .chain(data.cinert()[1..].iter().flatten())
                .chain(data.cvel()[1..].iter().flatten())
                .chain(&data.qfrc_actuator()[6..])
                .chain(data.cfrc_ext()[1..].iter().flatten())
                .copied()
                .collect(),
        }
    }

    /// Gymnasium's `is_healthy` (HalfCheetah is always healthy).
    fn is_healthy(self, data: &Data) -> bool {
        let (qpos, qvel) = (data.qpos(), data.qvel());
        match self {
            Task::Hopper => {
                let state = qpos[2..].iter().chain(qvel);
                state.clone().all(|&s| inside(s, (-100.0, 100.0)))
                    && inside(qpos[1], (0.7, f64::INFINITY))
                    && inside(qpos[2], (-0.2, 0.2))
            }
            Task::Walker2d => inside(qpos[1], (0.8, 2.0)) && inside(qpos[2], (-1.0, 1.0)),
            Task::HalfCheetah => true,
            Task::Ant => {
                qpos.iter().chain(qvel).all(|s| s.is_finite()) && (0.2..=1.0).contains(&qpos[2])
            }
            Task::Humanoid => inside(qpos[2], (1.0, 2.0)),
        }
    }

    /// Reward, termination and info after a step with `action` that moved the tracked
    /// position at `velocity`.
    pub(super) fn outcome(
        self,
        data: &Data,
        action: &[f64],
        velocity: [f64; 2],
        init_qpos: &[f64],
    ) -> Outcome {
        let qpos = data.qpos();
        let healthy = self.is_healthy(data);
        let [x_velocity, y_velocity] = velocity;
        match self {
            Task::Hopper | Task::Walker2d => {
                let forward = 1.0 * x_velocity;
                let survive = if healthy { 1.0 } else { 0.0 };
                let ctrl_cost = 1e-3 * sum_of_squares(action.iter().copied());
                Outcome {
                    reward: (forward + survive) - ctrl_cost,
                    terminated: !healthy,
                    info: info(&[
                        ("x_position", qpos[0]),
                        ("z_distance_from_origin", qpos[1] - init_qpos[1]),
                        ("x_velocity", x_velocity),
                        ("reward_forward", forward),
                        ("reward_ctrl", -ctrl_cost),
                        ("reward_survive", survive),
                    ]),
                }
            }
            Task::HalfCheetah => {
                let forward = 1.0 * x_velocity;
                let ctrl_cost = 0.1 * sum_of_squares(action.iter().copied());
                Outcome {
                    reward: forward - ctrl_cost,
                    terminated: false,
                    info: info(&[
                        ("x_position", qpos[0]),
                        ("x_velocity", x_velocity),
                        ("reward_forward", forward),
                        ("reward_ctrl", -ctrl_cost),
                    ]),
                }
            }
            Task::Ant | Task::Humanoid => {
                let cfrc_ext = data.cfrc_ext().iter().flatten();
                let (forward, survive, ctrl_cost, contact_cost) = if self == Task::Ant {
                    (
                        x_velocity * 1.0,
                        if healthy { 1.0 } else { 0.0 },
                        0.5 * sum_of_squares(action.iter().copied()),
                        5e-4 * sum_of_squares(cfrc_ext.map(|f| f.clamp(-1.0, 1.0))),
                    )
                } else {
                    (
                        1.25 * x_velocity,
                        if healthy { 5.0 } else { 0.0 },
                        0.1 * sum_of_squares(data.ctrl().iter().copied()),
                        (5e-7 * sum_of_squares(cfrc_ext.copied())).clamp(f64::NEG_INFINITY, 10.0),
                    )
                };
                Outcome {
                    reward: (forward + survive) - (ctrl_cost + contact_cost),
                    terminated: !healthy,
                    info: info(&[
                        ("x_position", qpos[0]),
                        ("y_position", qpos[1]),
                        ("distance_from_origin", norm2(qpos[0], qpos[1])),
                        ("x_velocity", x_velocity),
                        ("y_velocity", y_velocity),
                        ("reward_forward", forward),
                        ("reward_ctrl", -ctrl_cost),
                        ("reward_contact", -contact_cost),
                        ("reward_survive", survive),
                    ]),
                }
            }
        }
    }

    /// Gymnasium's `_get_reset_info` (Humanoid's `tendon_length` and `tendon_velocity` are
    /// arrays, which [`crate::Info`]'s scalar values leave out, as the Gymnasium adapter does).
    pub(super) fn reset_info(self, data: &Data, init_qpos: &[f64]) -> BTreeMap<String, f64> {
        let qpos = data.qpos();
        match self {
            Task::Hopper | Task::Walker2d => info(&[
                ("x_position", qpos[0]),
                ("z_distance_from_origin", qpos[1] - init_qpos[1]),
            ]),
            Task::HalfCheetah => info(&[("x_position", qpos[0])]),
            Task::Ant | Task::Humanoid => info(&[
                ("x_position", qpos[0]),
                ("y_position", qpos[1]),
                ("distance_from_origin", norm2(qpos[0], qpos[1])),
            ]),
        }
    }
}

/// `np.linalg.norm([x, y])`: the square root of the dot product.
fn norm2(x: f64, y: f64) -> f64 {
    (x * x + y * y).sqrt()
}

/// Humanoid's `mass_center`: `sum(body_mass * xipos, axis=0) / sum(body_mass)`, first two
/// coordinates.
fn mass_center(data: &Data) -> [f64; 2] {
    let mass = data.model().body_mass();
    let xipos = data.xipos();
    let mut weighted = [0.0f64; 2];
    for (m, p) in mass.iter().zip(xipos) {
        weighted[0] += m * p[0];
        weighted[1] += m * p[1];
    }
    let total = numpy_sum(mass);
    [weighted[0] / total, weighted[1] / total]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numpy_sum_follows_the_pairwise_order() {
        // 1e16 + 1 + ... loses the ones when summed left to right, but not pairwise.
        let a = [1.0, 2.0, 3.0];
        assert_eq!(numpy_sum(&a), 6.0);
        let mut b = vec![1.0; 17];
        b[0] = 1e16;
        // r = [1e16+1+1, 1+1, ...]; the tree adds the small ones first.
        let r0 = (1e16 + 1.0) + 1.0;
        let tree = ((r0 + 2.0) + (2.0 + 2.0)) + ((2.0 + 2.0) + (2.0 + 2.0));
        assert_eq!(numpy_sum(&b), 0.0 + (tree + 1.0));
        let long: Vec<f64> = (0..300).map(|i| i as f64 * 0.1).collect();
        let halves = pairwise_sum(&long[..144]) + pairwise_sum(&long[144..]);
        assert_eq!(numpy_sum(&long), 0.0 + halves);
    }
}
