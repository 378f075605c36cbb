//! Each network's optimizer (`[policy_optimizer]`, `[value_optimizer]`) and the learning-rate
//! schedule (`lr_schedule`).

use serde::{Deserialize, Serialize};

/// Which optimizer a network steps with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimizerName {
    /// Adam; `weight_decay` adds `weight_decay * parameter` to the gradient (L2, as PyTorch's
    /// `Adam(weight_decay=..)`).
    #[default]
    Adam,
    /// AdamW: decoupled weight decay, `parameter * (1 - lr * weight_decay)` before Adam's step.
    #[serde(rename = "adamw")]
    AdamW,
}

/// One network's optimizer: `[policy_optimizer]` or `[value_optimizer]` (the epsilon is the
/// shared `adam_epsilon`, the learning rate `policy_lr` or `value_lr`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizerConfig {
    /// `adam` or `adamw`.
    pub name: OptimizerName,
    /// The first moment's decay.
    pub beta_1: f64,
    /// The second moment's decay.
    pub beta_2: f64,
    /// Weight decay (0: none): L2 for Adam, decoupled for AdamW.
    pub weight_decay: f64,
}

impl Default for OptimizerConfig {
    /// Adam with betas 0.9 and 0.999 and no weight decay, as in the paper.
    fn default() -> Self {
        Self {
            name: OptimizerName::Adam,
            beta_1: 0.9,
            beta_2: 0.999,
            weight_decay: 0.0,
        }
    }
}

impl OptimizerConfig {
    /// Adam with betas 0.9 and 0.999 and no weight decay ([`Default`]).
    pub fn new() -> Self {
        Self::default()
    }

    /// With another optimizer.
    pub fn with_name(self, name: OptimizerName) -> Self {
        Self { name, ..self }
    }

    /// With another first-moment decay.
    pub fn with_beta_1(self, beta_1: f64) -> Self {
        Self { beta_1, ..self }
    }

    /// With another second-moment decay.
    pub fn with_beta_2(self, beta_2: f64) -> Self {
        Self { beta_2, ..self }
    }

    /// With weight decay.
    pub fn with_weight_decay(self, weight_decay: f64) -> Self {
        Self {
            weight_decay,
            ..self
        }
    }

    /// Why these settings cannot train, naming the table (`key`), if they cannot.
    pub(crate) fn problem(&self, key: &str) -> Option<String> {
        let beta = |b: f64| (0.0..1.0).contains(&b);
        if !beta(self.beta_1) || !beta(self.beta_2) {
            Some(format!(
                "{key}.beta_1 and {key}.beta_2 must lie in [0, 1), got {} and {}",
                self.beta_1, self.beta_2
            ))
        } else if !(self.weight_decay >= 0.0 && self.weight_decay.is_finite()) {
            Some(format!(
                "{key}.weight_decay must be 0 or more, got {}",
                self.weight_decay
            ))
        } else {
            None
        }
    }

    /// The module optimizer of these settings with `epsilon`: critic's one-pass Adam where it
    /// computes the step (Adam without weight decay, any betas), Burn's optimizer otherwise.
    pub(crate) fn init(&self, epsilon: f64) -> burn::optim::ModuleOptimizer {
        use burn::optim::decay::WeightDecayConfig;
        let (b1, b2, eps) = (self.beta_1 as f32, self.beta_2 as f32, epsilon as f32);
        match self.name {
            OptimizerName::Adam if self.weight_decay == 0.0 => {
                crate::flex::adam::FusedAdam::with_betas(b1, b2, eps).into()
            }
            OptimizerName::Adam => burn::optim::AdamConfig::new()
                .with_beta_1(b1)
                .with_beta_2(b2)
                .with_epsilon(eps)
                .with_weight_decay(Some(WeightDecayConfig::new(self.weight_decay as f32)))
                .init(),
            OptimizerName::AdamW => burn::optim::AdamWConfig::new()
                .with_beta_1(b1)
                .with_beta_2(b2)
                .with_epsilon(eps)
                .with_weight_decay(self.weight_decay as f32)
                .init(),
        }
    }
}

/// A Burn optimizer config that [`crate::TrainerBuilder::optimizers`] takes: Burn's
/// `AdamConfig` or `AdamWConfig`, or critic's [`OptimizerConfig`]. Burn's settings are read
/// through their serde form; what critic does not train with (AMSGrad, Burn's own gradient
/// clipping, cautious weight decay) is refused with what to use instead. Burn's configs carry
/// their own epsilon; the two networks' must agree, and replace `adam_epsilon`.
pub trait OptimizerChoice {
    /// The settings, and the epsilon if the config carries one; or why they cannot train.
    fn settings(&self) -> Result<(OptimizerConfig, Option<f64>), String>;
}

impl OptimizerChoice for OptimizerConfig {
    fn settings(&self) -> Result<(OptimizerConfig, Option<f64>), String> {
        Ok((*self, None))
    }
}

/// The settings of a Burn optimizer config, read from its serde form.
fn burn_settings(
    name: OptimizerName,
    config: &impl Serialize,
) -> Result<(OptimizerConfig, Option<f64>), String> {
    let value = serde_json::to_value(config).map_err(|e| e.to_string())?;
    let num = |key: &str| value.get(key).and_then(serde_json::Value::as_f64);
    let set = |key: &str| {
        value
            .get(key)
            .is_some_and(|v| !v.is_null() && *v != serde_json::Value::Bool(false))
    };
    let label = match name {
        OptimizerName::Adam => "AdamConfig",
        OptimizerName::AdamW => "AdamWConfig",
    };
    for (key, instead) in [
        ("amsgrad", "critic trains with Adam's plain second moment"),
        (
            "grad_clipping",
            "critic clips each network's global gradient norm itself: set max_grad_norm",
        ),
        ("cautious_weight_decay", "use plain weight decay"),
    ] {
        if set(key) {
            return Err(format!("{label} with {key} is not supported: {instead}"));
        }
    }
    let weight_decay = match name {
        OptimizerName::AdamW => num("weight_decay"),
        OptimizerName::Adam => value
            .get("weight_decay")
            .and_then(|d| d.get("penalty"))
            .and_then(serde_json::Value::as_f64)
            .or(Some(0.0)),
    };
    match (num("beta_1"), num("beta_2"), num("epsilon"), weight_decay) {
        (Some(beta_1), Some(beta_2), Some(epsilon), Some(weight_decay)) => Ok((
            OptimizerConfig {
                name,
                beta_1,
                beta_2,
                weight_decay,
            },
            Some(epsilon),
        )),
        _ => Err(format!(
            "{label}'s settings could not be read (beta_1, beta_2, epsilon, weight_decay): {value}"
        )),
    }
}

impl OptimizerChoice for burn::optim::AdamConfig {
    fn settings(&self) -> Result<(OptimizerConfig, Option<f64>), String> {
        burn_settings(OptimizerName::Adam, self)
    }
}

impl OptimizerChoice for burn::optim::AdamWConfig {
    fn settings(&self) -> Result<(OptimizerConfig, Option<f64>), String> {
        burn_settings(OptimizerName::AdamW, self)
    }
}

/// How the learning rates change over a run: the factor iteration `i` (from 1) of `n` applies
/// to `policy_lr` and `value_lr`. It depends on the iteration counter alone, so a resumed run
/// keeps the schedule (a resume that changes `total_steps` changes `n`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum LrSchedule {
    /// 1: the rates as set (the paper's).
    #[default]
    Constant,
    /// `1 - (i - 1) / n`, CleanRL's anneal: the full rate at iteration 1, `lr / n` at the last.
    Linear,
    /// `0.5 (1 + cos(pi (i - 1) / n))`: the full rate at iteration 1, falling to near 0.
    Cosine,
    /// A function of your own given to [`crate::TrainerBuilder::lr_schedule`], by its name.
    Custom(String),
}

impl LrSchedule {
    /// The factor of iteration `i` (from 1) of `n`, for the built-in schedules (`None` for a
    /// custom one, which the trainer computes).
    pub fn factor(&self, i: u64, n: u64) -> Option<f64> {
        let progress = (i.max(1) - 1) as f64 / n.max(1) as f64;
        match self {
            LrSchedule::Constant => Some(1.0),
            LrSchedule::Linear => Some(1.0 - progress),
            LrSchedule::Cosine => Some(0.5 * (1.0 + (std::f64::consts::PI * progress).cos())),
            LrSchedule::Custom(_) => None,
        }
    }
}

/// How `lr_schedule` is spelled in TOML.
#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum ScheduleSpelling {
    Name(String),
    Custom { custom: String },
}

impl Serialize for LrSchedule {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let name = |n: &str| ScheduleSpelling::Name(n.into());
        match self {
            LrSchedule::Constant => name("constant"),
            LrSchedule::Linear => name("linear"),
            LrSchedule::Cosine => name("cosine"),
            LrSchedule::Custom(custom) => ScheduleSpelling::Custom {
                custom: custom.clone(),
            },
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for LrSchedule {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let wrong = || {
            serde::de::Error::custom(
                "lr_schedule must be \"constant\", \"linear\", \"cosine\" or { custom = \"NAME\" } \
                 (a schedule of your own, given to TrainerBuilder::lr_schedule)",
            )
        };
        Ok(
            match ScheduleSpelling::deserialize(deserializer).map_err(|_: D::Error| wrong())? {
                ScheduleSpelling::Name(n) if n == "constant" => LrSchedule::Constant,
                ScheduleSpelling::Name(n) if n == "linear" => LrSchedule::Linear,
                ScheduleSpelling::Name(n) if n == "cosine" => LrSchedule::Cosine,
                ScheduleSpelling::Custom { custom } if !custom.trim().is_empty() => {
                    LrSchedule::Custom(custom)
                }
                _ => return Err(wrong()),
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_start_at_the_full_rate_and_fall_as_named() {
        let n = 4;
        let at = |s: &LrSchedule| (1..=n).map(|i| s.factor(i, n).unwrap()).collect::<Vec<_>>();
        assert_eq!(at(&LrSchedule::Constant), [1.0; 4]);
        assert_eq!(at(&LrSchedule::Linear), [1.0, 0.75, 0.5, 0.25]);
        let cosine = at(&LrSchedule::Cosine);
        assert_eq!(cosine[0], 1.0);
        assert!((cosine[2] - 0.5).abs() < 1e-12, "{cosine:?}");
        assert_eq!(LrSchedule::Custom("warm-up".into()).factor(1, n), None);
    }

    #[test]
    fn burns_configs_are_read_and_what_critic_does_not_do_is_refused() {
        use burn::optim::{AdamConfig, AdamWConfig, decay::WeightDecayConfig};
        let (adamw, eps) = AdamWConfig::new()
            .with_beta_2(0.99)
            .with_weight_decay(0.01)
            .with_epsilon(1e-6)
            .settings()
            .unwrap();
        assert_eq!(adamw.name, OptimizerName::AdamW);
        assert_eq!(
            (adamw.beta_1, adamw.beta_2),
            (0.9f32 as f64, 0.99f32 as f64)
        );
        assert_eq!(adamw.weight_decay, 0.01f32 as f64);
        assert_eq!(eps, Some(1e-6f32 as f64));
        let (adam, _) = AdamConfig::new()
            .with_weight_decay(Some(WeightDecayConfig::new(0.5)))
            .settings()
            .unwrap();
        assert_eq!((adam.name, adam.weight_decay), (OptimizerName::Adam, 0.5));
        let err = AdamConfig::new().with_amsgrad(true).settings().unwrap_err();
        assert!(err.contains("amsgrad is not supported"), "{err}");
    }

    #[test]
    fn bad_settings_name_their_key() {
        let c = OptimizerConfig::new().with_beta_2(1.0);
        let err = c.problem("value_optimizer").unwrap();
        assert!(
            err.contains("value_optimizer.beta_1 and value_optimizer.beta_2"),
            "{err}"
        );
        let c = OptimizerConfig::new().with_weight_decay(-1.0);
        assert!(
            c.problem("policy_optimizer")
                .unwrap()
                .contains("weight_decay")
        );
        assert_eq!(OptimizerConfig::new().problem("x"), None);
    }
}
