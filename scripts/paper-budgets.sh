#!/usr/bin/env bash
# Issue 18's experiments at the paper's budgets, as `critic sweep`s in two chains that run side by
# side (one core each), then `collect-results.sh` into docs/results:
#
#   A: the learning-rate study (Hopper-v5, 1M env steps, VPG-50 and PPO, policy_lr = value_lr =
#      1e-4, 3e-4, 7e-4, 1e-3, 3e-3), then HalfCheetah-v5 at 10M (VPG-100, PPO), then the same
#      with GAE lambda 1.0, then VPG-100 there without gradient clipping (seed 1), then the
#      second's seeds 4 and 5;
#   B: Hopper-v5 and Walker2d-v5 at 5M (VPG-100, PPO), then the same with GAE lambda 1.0, then
#      VPG-100 there without gradient clipping, then the first's seeds 4 and 5.
#
# The runs without clipping (max_grad_norm=inf) check one difference between the paper's table,
# which the presets follow (clip both networks' gradients to L2 norm 1.0), and the paper's
# published VPG script, which passes no --max-grad-norm and so does not clip.
#
#   nice -n 19 bash scripts/paper-budgets.sh            # both chains; many core-hours
#   nice -n 19 bash scripts/paper-budgets.sh A          # one chain
#   bash scripts/paper-budgets.sh collect               # finished runs into docs/results
#
# Stop it at any time (every run checkpoints) and run the same command again: finished runs are
# skipped and the others resume bit for bit. OUT (default sweeps/) holds the sweep folders;
# CRITIC_BIN is the critic binary (keep a copy beside the sweeps, outside the work tree, so that
# a rebuild does not change it under a running sweep); SEEDS (default 1-3); VENV the Python venv.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT=${OUT:-sweeps}
SEEDS=${SEEDS:-1-3}
bin=${CRITIC_BIN:-"${CARGO_TARGET_DIR:-target}/release/critic"}
common=(--jobs 1 --no-plot)
[ -n "${VENV:-}" ] && common+=(--python-venv "$VENV")
seeds=(--seeds "$SEEDS")
rates=(0.0001 0.0003 0.0007 0.001 0.003)

# The studies at the paper's budgets for ENVS at STEPS env steps, in folders named after NAME:
# the main table, the same with GAE lambda 1.0, VPG-100 without gradient clipping (seeds
# NOCLIP_SEEDS), then the main table's seeds 4 and 5.
budget_studies() {
  local envs=$1 steps=$2 name=$3 noclip_seeds=$4
  local grid=(--envs "$envs" --algos vpg:100,ppo --total-steps "$steps")
  "$bin" sweep "${grid[@]}" "${common[@]}" "${seeds[@]}" --out "$OUT/paper-$name"
  "$bin" sweep "${grid[@]}" --set gae_lambda=1.0 "${common[@]}" "${seeds[@]}" --out "$OUT/gae1-$name"
  "$bin" sweep --envs "$envs" --algos vpg:100 --total-steps "$steps" --set max_grad_norm=inf \
    "${common[@]}" --seeds "$noclip_seeds" --out "$OUT/no-clip-$name"
  "$bin" sweep "${grid[@]}" "${common[@]}" --seeds 4-5 --out "$OUT/paper-$name-seeds4-5"
}

chain_a() {
  for lr in "${rates[@]}"; do
    "$bin" sweep --envs Hopper --algos vpg:50,ppo --total-steps 1000000 \
      --set policy_lr=$lr --set value_lr=$lr "${common[@]}" "${seeds[@]}" --out "$OUT/lr-hopper-1m-$lr"
  done
  budget_studies HalfCheetah 10000000 10m-cheetah 1
}

chain_b() {
  budget_studies Hopper,Walker2d 5000000 5m-hopper-walker "$SEEDS"
}

collect() {
  local main=() lr=() noclip=()
  for d in "$OUT"/paper-* "$OUT"/gae1-*; do
    [ -d "$d" ] && main+=("$d")
  done
  for d in "$OUT"/lr-hopper-1m-*; do [ -d "$d" ] && lr+=("$d"); done
  for d in "$OUT"/no-clip-*; do [ -d "$d" ] && noclip+=("$d"); done
  [ ${#main[@]} -gt 0 ] && bash scripts/collect-results.sh "${main[@]}" --into docs/results/paper-budgets
  [ ${#lr[@]} -gt 0 ] && bash scripts/collect-results.sh "${lr[@]}" --into docs/results/lr-hopper-1m
  [ ${#noclip[@]} -gt 0 ] && bash scripts/collect-results.sh "${noclip[@]}" --into docs/results/no-grad-clip
  return 0
}

case "${1:-both}" in
  A) chain_a ;;
  B) chain_b ;;
  both) trap 'kill -INT $(jobs -p) 2>/dev/null; wait' INT TERM
        chain_a & chain_b & wait ;;
  collect) collect ;;
  *) echo "usage: bash scripts/paper-budgets.sh [A|B|both|collect]" >&2; exit 2 ;;
esac
