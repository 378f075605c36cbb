#!/usr/bin/env bash
# A project of its own that depends on critic (issue: critic as a library): a scratch crate
# in a temporary folder, outside this workspace, takes `critic` by path with its default
# features and type-checks a program that trains CartPole through the public API (the API's
# training itself is tested inside the workspace: tests/embed.rs), in an environment without
# the venv and without MuJoCo's variables. `cargo tree -e normal` of it must show no pyo3, clap
# or plotters. The target folder is shared (CARGO_TARGET_DIR, default this repo's target/): the
# check takes the dependencies `cargo doc -p critic` checked (scripts/test.sh runs it first), so
# it checks critic alone, where a build of its own would build Burn's stack once more.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$repo/target}"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/src"
cat > "$dir/Cargo.toml" <<TOML
[package]
name = "uses-critic"
version = "0.1.0"
edition = "2024"

[dependencies]
critic = { path = "$repo" }
TOML
cat > "$dir/src/main.rs" <<'RS'
use critic::{TrainConfig, Trainer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let config = TrainConfig::preset("vpg", "CartPole-v1")?;
    let mut trainer = Trainer::new(config)?;
    let mut eval = None;
    trainer.train(|s| {
        if let Some(e) = &s.eval {
            eval = Some(e.mean_return);
        }
    })?;
    let recent = trainer.recent_return().unwrap_or(0.0);
    let eval = eval.expect("the last iteration evaluates");
    println!("uses-critic: CartPole-v1 recent return {recent:.1}, evaluation {eval:.1}");
    // The threshold of critic's own learning test (tests/learning.rs).
    if recent < 475.0 || eval < 475.0 {
        return Err("VPG-50 did not balance CartPole".into());
    }
    Ok(())
}
RS
# The lock file of this repo, so that the scratch crate builds the same versions.
cp "$repo/Cargo.lock" "$dir/"
cd "$dir"
tree=$(cargo tree -e normal --offline 2>/dev/null || cargo tree -e normal)
if grep -E "^.*(pyo3|clap|plotters|indicatif|anyhow|ctrlc|mujoco-rs) v" <<<"$tree"; then
  echo "dependent-test.sh: critic's default features pull the crates above" >&2
  exit 1
fi
env -u CRITIC_VENV -u VIRTUAL_ENV -u MUJOCO_DYNAMIC_LINK_DIR -u PYTHONHOME -u PYTHONPATH \
  CARGO_TARGET_DIR="$target" cargo check --quiet
echo "dependent-test.sh: a crate outside the workspace type-checks against critic with its defaults"
