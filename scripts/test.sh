#!/usr/bin/env bash
# critic's whole test suite: the README's test command, and what CI runs.
#
# Installs what the tests need first (the Python venv of requirements.txt, for the Gymnasium and
# MuJoCo tests), then builds and tests everything in release: the training tests need optimised
# code, and one profile means one build of Burn. Then runs the env crate's tests that only exist
# without the `gymnasium` feature (tests/gymnasium_disabled.rs: Gymnasium names give
# "feature off", native envs still work), builds the benches, and finally checks that a critic
# built without the features still compiles, trains on a pure-Rust env and refuses a MuJoCo one,
# and that one built with Gymnasium but without native MuJoCo trains Hopper through the adapter
# (both with the test build's dependencies, so that they rebuild critic alone).
#
# The other Burn backends are built in, once, in the same target folder: `ndarray` and `wgpu`
# are tested (wgpu on Mesa's software Vulkan driver, installed here when missing and the machine
# allows it; otherwise its tests print SKIPPED with the reason), and `cuda` and `vulkan` are type-checked
# (DOCS_RS=1 keeps CubeCL's build script from downloading LLVM).
#
# `cargo test` runs with --no-fail-fast, so that one failing test binary does not hide the
# others' results. A test that cannot run here prints `SKIPPED [component] ...` and passes;
# each such line also goes to $CRITIC_SKIP_LOG (tests/support/skip.rs), and the script lists
# them all at its end, whether it passed or failed. As root, where this script and
# setup-python.sh install Vulkan, OpenGL, Slurm and the venv themselves (and can mount tmpfs), a
# skip of any of those components fails the run: it means an install went wrong.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

# The components a root run provides itself: skipping one of them is a failure.
provided="vulkan opengl slurm tensorboard tmpfs"
export CRITIC_SKIP_LOG
CRITIC_SKIP_LOG=$(mktemp /tmp/critic-skips.XXXXXX)
list_skips() {
  local n
  n=$(wc -l < "$CRITIC_SKIP_LOG")
  echo "scripts/test.sh: $n skipped test part(s)"
  sed 's/^/  /' "$CRITIC_SKIP_LOG"
}
slurm_pid=""
trap 'status=$?; [ -z "$slurm_pid" ] || kill "$slurm_pid" 2>/dev/null; list_skips
      rm -f "$CRITIC_SKIP_LOG"; exit $status' EXIT
# Fails the run, as root, when a provided component was skipped.
check_skips() {
  [ "$(id -u)" = 0 ] || return 0
  local missing=""
  for c in $provided; do
    if grep -q "^SKIPPED \[$c\]" "$CRITIC_SKIP_LOG"; then missing="$missing $c"; fi
  done
  if [ -n "$missing" ]; then
    echo "scripts/test.sh: running as root, yet tests skipped for want of:$missing" \
      "(this script installs them as root; see the SKIPPED lines below)" >&2
    exit 1
  fi
}

# Formatting first: it takes a second and fails before any build.
cargo fmt --all -- --check

bash scripts/setup-python.sh
export CRITIC_VENV="$PWD/.venv"
# Mesa's llvmpipe (the wgpu tests' device) adds its reductions in an order that changes with
# its worker threads and the machine's load; one thread makes seeded wgpu runs repeat bit for bit.
export LP_NUM_THREADS=1

# Mesa's Vulkan driver (device "llvmpipe") for the wgpu tests on a machine without a GPU.
if ! ls /usr/share/vulkan/icd.d/lvp_icd.*.json >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "test.sh: installing mesa-vulkan-drivers for the wgpu tests"
    apt-get install -y --no-install-recommends mesa-vulkan-drivers >/dev/null 2>&1 \
      || { apt-get update >/dev/null 2>&1 \
           && apt-get install -y --no-install-recommends mesa-vulkan-drivers >/dev/null 2>&1; } \
      || echo "test.sh: could not install mesa-vulkan-drivers; the wgpu tests will be skipped"
  else
    echo "test.sh: no Vulkan driver and no root/apt-get to install mesa-vulkan-drivers;" \
      "the wgpu tests will be skipped"
  fi
fi

# fault-injection: the crash-safety tests kill runs at exact points (src/fault.rs).
features="ndarray,wgpu,fault-injection,rl"
cargo test --release --workspace --features "$features" --no-run
# `critic sweep --launcher slurm` against a real one-node Slurm (SKIPPED without root/apt-get),
# beside the rest of the suite: its tests mostly wait for Slurm, and their runs are paced
# (cli/tests/slurm.rs). The test binary is taken from the build above, so that the script's
# cargo never waits for the test run's lock, and target/release/critic is not rebuilt until
# the Slurm tests are over.
slurm_log=$(mktemp /tmp/critic-slurm-test.XXXXXX)
SLURM_TEST_BIN=$(bash scripts/slurm-test.sh --binary "$features")
export SLURM_TEST_BIN
bash scripts/slurm-test.sh "$features" >"$slurm_log" 2>&1 &
slurm_pid=$!
# Waits for the Slurm tests and prints what they printed; fails the run if they failed.
slurm_done() {
  local rc=0
  wait "$slurm_pid" || rc=$?
  slurm_pid=""
  cat "$slurm_log"
  rm -f "$slurm_log"
  [ "$rc" = 0 ] || { echo "scripts/test.sh: the Slurm tests failed (exit $rc)" >&2; exit "$rc"; }
}
cargo test --release --workspace --features "$features" --no-fail-fast || { slurm_done; exit 1; }
# The committed results regenerate from their committed runs, byte for byte (only plotting).
bash scripts/check-results.sh
# Without the default features too, so that the code without Python and without the other
# backends is type-checked as well.
DOCS_RS=1 cargo check --release -p critic-cli --no-default-features --features cuda,vulkan
# This file is compiled out when the feature is on, so the workspace run above skips it.
cargo test --release -p critic-envs --no-default-features --test gymnasium_disabled
cargo build --release --workspace --benches --features "$features"
# The library's examples, each a complete program that trains briefly (the test build's
# features, so nothing is built again but the examples).
# (`cargo test --workspace` built them; this only makes sure, with the same features.)
cargo build --release --workspace --examples --features "$features"
for example in custom_env custom_network custom_update; do
  "${CARGO_TARGET_DIR:-target}/release/examples/$example"
done
# The API docs build without a warning (broken or private links), with the library's default
# features and with all of its env and figure features.
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps -p critic -p critic-envs
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps -p critic --features plots,gymnasium,mujoco,rl
# A crate of its own, outside the workspace, takes critic with its default features.
bash scripts/dependent-test.sh
# The three crates package for crates.io (critic-envs, critic, critic-cli; the verify build
# would build Burn's stack again, so it is left to a release by hand).
cargo package --no-verify --allow-dirty --workspace
slurm_done

# Without Python support (this replaces target/release/critic, kept aside and put back below).
full_bin="$(mktemp -d /tmp/critic-full.XXXXXX)/critic"
cp -p "${CARGO_TARGET_DIR:-target}/release/critic" "$full_bin"
# The backends and one bench come along only so that every dependency is built with the same
# features as by the test build above (a bench brings the dev-dependencies' features in, and
# Cargo.toml names the crates whose features numpy turns on): then these builds recompile
# critic alone, not Burn's whole stack again.
same_deps=(-p critic-cli -p critic --features "$features" --bin critic --bench vpg_update)
cargo build --release --no-default-features "${same_deps[@]}"
out=$(mktemp -d)
bin="${CARGO_TARGET_DIR:-target}/release/critic"
"$bin" --algo vpg --value-steps 5 --env CartPole-v1 --total-steps 4096 --out "$out/run"
test -s "$out/run/progress.csv"
if msg=$("$bin" --env Walker2d --total-steps 10 --out "$out/w" 2>&1); then
  echo "a build without the gymnasium feature trained on Walker2d" >&2
  exit 1
fi
grep -q "feature off" <<<"$msg" || { echo "unexpected error: $msg" >&2; exit 1; }
# With Gymnasium but without the native MuJoCo envs (a venv elsewhere, or no libmujoco link at
# build time): MuJoCo names go through the adapter.
cargo build --release --no-default-features --features gymnasium "${same_deps[@]}"
msg=$("$bin" --env Hopper --total-steps 2048 --out "$out/h" 2>&1) || { echo "$msg" >&2; exit 1; }
grep -q "env Hopper-v5: Gymnasium adapter" <<<"$msg" || { echo "unexpected: $msg" >&2; exit 1; }
rm -rf "$out"
# Last, the full binary again (native MuJoCo and Gymnasium, as the test build made it), so that
# target/release/critic is the one the README's commands use.
mv "$full_bin" "$bin"
rmdir "$(dirname "$full_bin")"
out=$(mktemp -d)
msg=$("$bin" --env Hopper --total-steps 2048 --out "$out/h" 2>&1) || { echo "$msg" >&2; exit 1; }
grep -q "env Hopper-v5: native MuJoCo" <<<"$msg" || { echo "not the native build: $msg" >&2; exit 1; }
rm -rf "$out"
check_skips
echo "scripts/test.sh: all checks passed"
