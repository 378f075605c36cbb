//! The `networks` key: which networks a run trains, critic's MLPs or the program's own.

use serde::{Deserialize, Serialize};

/// Which networks a run trains: critic's MLPs, sized by `[actor]` and `[critic]` (`"mlp"`), or
/// networks of the program's own (`{ custom = "NAME" }`, with the name
/// [`crate::TrainerBuilder::networks`] or [`crate::TrainerBuilder::networks_named`] gives
/// them). A run of one's own networks records no `[actor]` or `[critic]` table, which would
/// describe networks it never built, and a resume must give networks of the same name.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Networks {
    /// critic's MLPs of `[actor]` and `[critic]`.
    #[default]
    Mlp,
    /// Networks of the program's own, by name.
    Custom(String),
}

impl Networks {
    /// Whether these are critic's own MLPs.
    pub fn is_mlp(&self) -> bool {
        *self == Networks::Mlp
    }
}

/// How `networks` is spelled in TOML.
#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum Spelling {
    Name(String),
    Custom { custom: String },
}

impl Serialize for Networks {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            Networks::Mlp => Spelling::Name("mlp".into()),
            Networks::Custom(name) => Spelling::Custom {
                custom: name.clone(),
            },
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for Networks {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let wrong = || {
            serde::de::Error::custom(
                "networks must be \"mlp\" (critic's networks of [actor] and [critic]) or \
                 { custom = \"NAME\" } (networks of your own, given to TrainerBuilder::networks)",
            )
        };
        match Spelling::deserialize(deserializer).map_err(|_: D::Error| wrong())? {
            Spelling::Name(name) if name == "mlp" => Ok(Networks::Mlp),
            Spelling::Custom { custom } if !custom.trim().is_empty() => {
                Ok(Networks::Custom(custom))
            }
            _ => Err(wrong()),
        }
    }
}

/// The name [`crate::TrainerBuilder::networks`] gives networks of types `P` and `V`: their
/// type names without module paths, `MyActor+MyCritic`.
pub(crate) fn name_of<P, V>() -> String {
    fn short<T>() -> String {
        let full = std::any::type_name::<T>();
        // `a::b::C<d::E>` -> `C<E>`: each path segment's last part.
        let mut out = String::new();
        let mut word = String::new();
        for c in full.chars() {
            if c.is_alphanumeric() || c == '_' || c == ':' {
                word.push(c);
            } else {
                out.push_str(word.rsplit("::").next().unwrap_or(""));
                word.clear();
                out.push(c);
            }
        }
        out.push_str(word.rsplit("::").next().unwrap_or(""));
        out
    }
    format!("{}+{}", short::<P>(), short::<V>())
}

/// `toml` (a whole config) without its `[actor]` and `[critic]` tables.
pub(crate) fn without_mlp_tables(toml: &str) -> String {
    let mut out = String::with_capacity(toml.len());
    let mut skipping = false;
    for line in toml.split_inclusive('\n') {
        if line.starts_with('[') {
            let header = line.trim();
            skipping = header == "[actor]" || header == "[critic]";
        }
        if !skipping {
            out.push_str(line);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_type_name_loses_its_paths() {
        assert_eq!(
            name_of::<crate::nn::Actor, Vec<crate::nn::Critic>>(),
            "Actor+Vec<Critic>"
        );
    }

    #[test]
    fn networks_are_spelled_mlp_or_custom_and_nothing_else() {
        #[derive(Serialize, Deserialize, PartialEq, Debug)]
        struct T {
            networks: Networks,
        }
        for (text, want) in [
            ("networks = \"mlp\"", Networks::Mlp),
            (
                "networks = { custom = \"MyActor+MyCritic\" }",
                Networks::Custom("MyActor+MyCritic".into()),
            ),
        ] {
            let t: T = toml::from_str(text).unwrap();
            assert_eq!(t.networks, want);
            assert_eq!(
                toml::from_str::<T>(&toml::to_string(&t).unwrap()).unwrap(),
                t
            );
        }
        for bad in [
            "networks = \"cnn\"",
            "networks = { custom = \"\" }",
            "networks = 3",
        ] {
            let err = toml::from_str::<T>(bad).unwrap_err().to_string();
            assert!(err.contains("networks must be \"mlp\""), "{bad}: {err}");
        }
    }
}
