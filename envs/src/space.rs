//! Observation and action spaces: Gymnasium's `Box` and `Discrete`.

use serde::{Deserialize, Serialize};

use crate::Action;

/// A box in R^n: per-element bounds (which may be infinite) and a shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoxSpace {
    /// Lower bound of each element, flattened row-major.
    #[serde(with = "bounds")]
    pub low: Vec<f64>,
    /// Upper bound of each element, flattened row-major.
    #[serde(with = "bounds")]
    pub high: Vec<f64>,
    /// Shape of one element of the space (`[17]` for Hopper's observations).
    pub shape: Vec<usize>,
}

impl BoxSpace {
    /// A box with the given bounds; `shape` defaults to `[low.len()]`.
    ///
    /// # Panics
    /// If `low` and `high` differ in length, or some `low > high`: spaces are built by env code,
    /// so a bad one is a bug in that env.
    pub fn new(low: Vec<f64>, high: Vec<f64>) -> Self {
        assert_eq!(low.len(), high.len(), "Box bounds differ in length");
        assert!(
            low.iter().zip(&high).all(|(l, h)| l <= h),
            "Box has low > high"
        );
        let shape = vec![low.len()];
        Self { low, high, shape }
    }

    /// A box with the same bounds `[low, high]` for each of `n` elements.
    pub fn uniform(low: f64, high: f64, n: usize) -> Self {
        Self::new(vec![low; n], vec![high; n])
    }

    /// Number of scalar elements (the product of the shape).
    pub fn flat_dim(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether `x` has the right length and lies within the bounds.
    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.flat_dim()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(v, (l, h))| *v >= *l && *v <= *h)
    }

    /// Clamps `x` into the bounds, element by element.
    pub fn clip(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(self.low.iter().zip(&self.high))
            .map(|(v, (l, h))| v.clamp(*l, *h))
            .collect()
    }

    /// Whether every bound is finite.
    pub fn is_bounded(&self) -> bool {
        self.low.iter().chain(&self.high).all(|v| v.is_finite())
    }
}

/// A Gymnasium space: the kinds critic's networks know how to handle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Space {
    /// Continuous values within bounds.
    Box(BoxSpace),
    /// One of `n` choices, `0..n`.
    Discrete(usize),
}

impl Space {
    /// Number of scalars a flat vector of this space holds (`1` for Discrete).
    pub fn flat_dim(&self) -> usize {
        match self {
            Space::Box(b) => b.flat_dim(),
            Space::Discrete(_) => 1,
        }
    }

    /// The Box inside, if this is one.
    pub fn as_box(&self) -> Option<&BoxSpace> {
        match self {
            Space::Box(b) => Some(b),
            Space::Discrete(_) => None,
        }
    }

    /// `action` as an env of this space receives it: a Box action clipped into the bounds, as
    /// Gymnasium's `ClipAction` does; other actions unchanged. A Box action with the wrong
    /// number of values is an error that says how many were expected.
    pub fn clip_action(&self, action: &Action) -> Result<Action, String> {
        match (action, self) {
            (Action::Box(a), Space::Box(b)) if a.len() != b.flat_dim() => Err(format!(
                "expected a Box action of {} values, got {}",
                b.flat_dim(),
                a.len()
            )),
            (Action::Box(a), Space::Box(b)) => Ok(Action::Box(b.clip(a))),
            (a, _) => Ok(a.clone()),
        }
    }

    /// A short description for error messages, like `Box([17])` or `Discrete(2)`.
    pub fn describe(&self) -> String {
        match self {
            Space::Box(b) => format!("Box({:?})", b.shape),
            Space::Discrete(n) => format!("Discrete({n})"),
        }
    }
}

/// Bounds in JSON and TOML, which have no infinities: infinite bounds are written as the
/// strings `"inf"` and `"-inf"`.
mod bounds {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Bound {
        Finite(f64),
        Named(String),
    }

    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        let named = |x: f64| match x {
            f64::INFINITY => Bound::Named("inf".into()),
            f64::NEG_INFINITY => Bound::Named("-inf".into()),
            x => Bound::Finite(x),
        };
        v.iter().map(|x| named(*x)).collect::<Vec<_>>().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Vec::<Bound>::deserialize(d)?
            .into_iter()
            .map(|b| match b {
                Bound::Finite(x) => Ok(x),
                Bound::Named(n) if n == "inf" => Ok(f64::INFINITY),
                Bound::Named(n) if n == "-inf" => Ok(f64::NEG_INFINITY),
                Bound::Named(n) => Err(serde::de::Error::custom(format!("`{n}` is not a bound"))),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn infinite_bounds_survive_json() {
        let s = Space::Box(BoxSpace::new(
            vec![f64::NEG_INFINITY, -1.5],
            vec![f64::INFINITY, 2.0],
        ));
        let text = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<Space>(&text).unwrap(), s);
    }
}
