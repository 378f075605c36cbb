//! Helpers shared by the integration tests.
#![allow(dead_code)]

use critic::{TrainConfig, Trainer};

/// Trains `config` (on `config.device`) with an evaluation env; returns the mean return of the
/// last 20 training episodes and the final deterministic evaluation's mean return.
pub fn train(config: TrainConfig) -> (f64, f64) {
    let mut trainer = Trainer::new(config).unwrap();
    let mut last_eval = None;
    trainer
        .train(|s| {
            if let Some(e) = &s.eval {
                last_eval = Some(e.mean_return);
            }
        })
        .unwrap();
    (
        trainer.recent_return().unwrap(),
        last_eval.expect("the last iteration evaluates"),
    )
}

/// Each seed's result of one learning test: the recent training return and the last
/// evaluation's mean return.
pub struct SeedResults {
    /// The test's name, for the messages.
    pub name: &'static str,
    /// `(seed, recent, eval)`, in seed order.
    pub runs: Vec<(u64, f64, f64)>,
}

/// Trains `train(seed)` for each of `seeds`, printing each result as it comes
/// (`--nocapture` shows them).
///
/// `CRITIC_LEARNING_SEEDS` replaces the seeds (`1-10`, or `1,4,7`): that measures the
/// distribution of a test's setting with the test's own code, e.g.
/// `CRITIC_LEARNING_SEEDS=1-10 cargo test --release --test learning -- --nocapture`.
pub fn over_seeds(
    name: &'static str,
    seeds: &[u64],
    mut train: impl FnMut(u64) -> (f64, f64),
) -> SeedResults {
    let seeds = match std::env::var("CRITIC_LEARNING_SEEDS") {
        Ok(spec) => parse_seeds(&spec),
        Err(_) => seeds.to_vec(),
    };
    let runs = seeds
        .into_iter()
        .map(|seed| {
            let (recent, eval) = train(seed);
            println!("{name}: seed {seed}: recent {recent:.1}, eval {eval:.1}");
            (seed, recent, eval)
        })
        .collect();
    SeedResults { name, runs }
}

/// `1-10` or `1,4,7` (or both, `1-3,7`).
fn parse_seeds(spec: &str) -> Vec<u64> {
    let bad = || panic!("CRITIC_LEARNING_SEEDS={spec}: give seeds as 1-10 or 1,4,7");
    let mut seeds = Vec::new();
    for part in spec.split(',').map(str::trim) {
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (a.parse::<u64>(), b.parse::<u64>());
                let (Ok(a), Ok(b)) = (a, b) else { bad() };
                seeds.extend(a..=b);
            }
            None => seeds.push(part.parse().unwrap_or_else(|_| bad())),
        }
    }
    if seeds.is_empty() {
        bad()
    }
    seeds
}

impl SeedResults {
    /// The median over the seeds of the recent return and of the evaluation's (the mean of the
    /// two middle ones for an even count).
    pub fn medians(&self) -> (f64, f64) {
        let median = |mut xs: Vec<f64>| {
            xs.sort_by(f64::total_cmp);
            let n = xs.len();
            (xs[(n - 1) / 2] + xs[n / 2]) / 2.0
        };
        (
            median(self.runs.iter().map(|r| r.1).collect()),
            median(self.runs.iter().map(|r| r.2).collect()),
        )
    }

    /// Asserts that the medians reach `recent_min` and `eval_min`.
    pub fn assert_medians(&self, recent_min: f64, eval_min: f64) {
        let (recent, eval) = self.medians();
        assert!(
            recent >= recent_min && eval >= eval_min,
            "{}: the median over seeds is recent {recent:.1}, eval {eval:.1}; it must reach \
             {recent_min} and {eval_min} (each seed: {:?})",
            self.name,
            self.runs
        );
    }
}
