#!/usr/bin/env bash
# The rest of the paper at its budgets, as `critic sweep`s in three chains (one core each), then
# `collect-results.sh` into docs/results:
#
#   A: Ant-v5 and Humanoid-v5 at 10M env steps: VPG-100 on Ant and VPG-50 on Humanoid (the
#      paper's script runs no K = 100 on Humanoid), PPO with the presets, and PPO with the
#      paper's settings for these two envs (minibatches of 512, 2 epochs);
#   B: the value-steps sweep at the budgets (VPG-1, VPG-10 and VPG-50 on Hopper-v5 and
#      Walker2d-v5 at 5M, HalfCheetah-v5 at 10M);
#   C: the ablations on Hopper-v5 at 1M (reward normalisation on and off for VPG-1, VPG-10 and
#      VPG-100; PPO with minibatches of 64, 256, 512 and 2048 at 10 epochs, and PPO with 1
#      epoch), about 1.5 core-hours.
#
# VPG-100 and PPO at 5M and 10M on Hopper, Walker2d and HalfCheetah are scripts/paper-budgets.sh.
#
#   nice -n 19 bash scripts/paper-whole.sh            # chains A and B side by side, then C
#   nice -n 19 bash scripts/paper-whole.sh C          # one chain
#   bash scripts/paper-whole.sh collect               # finished runs into docs/results
#   bash scripts/paper-whole.sh save                  # the sweeps' state into sweep-state/
#   bash scripts/paper-whole.sh restore               # ... and back into OUT, elsewhere
#
# Stop it at any time (every run checkpoints) and run the same command again: finished runs are
# skipped and the others resume bit for bit. On a machine that does not keep OUT (a fresh one),
# `save` packs what a resume needs of each run (config.toml, progress.csv, status, the latest
# checkpoint, and the events file of an unfinished one) into sweep-state/paper-whole.tar.gz, a
# file to commit, and `restore` unpacks it into OUT, where the same command then skips the
# finished runs and resumes the others.
# OUT (default sweeps/) holds the sweep folders;
# CRITIC_BIN is the critic binary (keep a copy beside the sweeps, outside the work tree, so that
# a rebuild does not change it under a running sweep); SEEDS (default 1-3).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT=${OUT:-sweeps}
SEEDS=${SEEDS:-1-3}
bin=${CRITIC_BIN:-"${CARGO_TARGET_DIR:-target}/release/critic"}
common=(--jobs 1 --no-plot --seeds "$SEEDS")

chain_a() {
  "$bin" sweep --envs Ant --algos vpg:100,ppo --total-steps 10000000 "${common[@]}" \
    --out "$OUT/paper-10m-ant"
  "$bin" sweep --envs Humanoid --algos vpg:50,ppo --total-steps 10000000 "${common[@]}" \
    --out "$OUT/paper-10m-humanoid"
  "$bin" sweep --envs Ant,Humanoid --algos ppo --set minibatch_size=512 --set epochs=2 \
    --total-steps 10000000 "${common[@]}" --out "$OUT/ppo-mb512-e2-10m-ant-humanoid"
}

chain_b() {
  "$bin" sweep --envs Hopper,Walker2d --algos vpg:1,vpg:10,vpg:50 --total-steps 5000000 \
    "${common[@]}" --out "$OUT/value-steps-5m-hopper-walker"
  "$bin" sweep --envs HalfCheetah --algos vpg:1,vpg:10,vpg:50 --total-steps 10000000 \
    "${common[@]}" --out "$OUT/value-steps-10m-cheetah"
}

chain_c() {
  "$bin" sweep --envs Hopper --algos vpg:1,vpg:10,vpg:100 --set normalize_rewards=true,false \
    --total-steps 1000000 "${common[@]}" --out "$OUT/ablation-reward-norm-hopper-1m"
  "$bin" sweep --envs Hopper --algos ppo --set minibatch_size=64,256,512,2048 \
    --total-steps 1000000 "${common[@]}" --out "$OUT/ablation-ppo-minibatch-hopper-1m"
  "$bin" sweep --envs Hopper --algos ppo --set epochs=1 \
    --total-steps 1000000 "${common[@]}" --out "$OUT/ablation-ppo-1-epoch-hopper-1m"
}

collect() {
  local whole=() ablations=()
  for d in "$OUT"/paper-10m-* "$OUT"/ppo-mb512-* "$OUT"/value-steps-*; do
    [ -d "$d" ] && whole+=("$d")
  done
  for d in "$OUT"/ablation-*; do [ -d "$d" ] && ablations+=("$d"); done
  [ ${#whole[@]} -gt 0 ] && bash scripts/collect-results.sh "${whole[@]}" --into docs/results/paper-whole
  [ ${#ablations[@]} -gt 0 ] && bash scripts/collect-results.sh "${ablations[@]}" --into docs/results/ablations-hopper-1m
  return 0
}

state=sweep-state/paper-whole.tar.gz

# OUT's sweeps as a resume needs them: each sweep's own files, and of each run its config,
# progress, status and newest checkpoint (older ones stay behind), with its events file while
# it is unfinished (a finished run's figures come from progress.csv).
save() {
  local list
  list=$(mktemp)
  (
    cd "$OUT"
    for sweep in paper-10m-* ppo-mb512-* value-steps-* ablation-*; do
      [ -d "$sweep/runs" ] || continue
      find "$sweep" -maxdepth 1 -type f ! -name .lock -print
      for run in "$sweep"/runs/*/; do
        run=${run%/}
        if grep -q '"finished"' "$run/status.json" 2>/dev/null; then
          find "$run" -maxdepth 1 -type f ! -name .lock ! -name 'events.out.tfevents.*' -print
        else
          find "$run" -maxdepth 1 -type f ! -name .lock -print
        fi
        latest=$(cat "$run/checkpoints/latest" 2>/dev/null || true)
        if [ -n "$latest" ] && [ -d "$run/checkpoints/$latest" ]; then
          echo "$run/checkpoints/latest"
          find "$run/checkpoints/$latest" -type f -print
        fi
      done
    done
  ) > "$list"
  mkdir -p sweep-state
  # A run under way may append to its progress.csv meanwhile (tar's exit 1): a resume drops
  # a cut last row.
  tar -C "$OUT" -czf "$state.tmp" --warning=no-file-changed -T "$list" || [ $? -eq 1 ]
  mv "$state.tmp" "$state"
  rm -f "$list"
  echo "paper-whole.sh: $(tar -tzf "$state" | grep -c '/status.json$') run(s) in $state ($(du -h "$state" | cut -f1))"
}

restore() {
  [ -f "$state" ] || { echo "paper-whole.sh: no $state to restore" >&2; exit 2; }
  mkdir -p "$OUT"
  tar -C "$OUT" -xzf "$state" --skip-old-files
  echo "paper-whole.sh: restored $state into $OUT"
}

case "${1:-both}" in
  A) chain_a ;;
  B) chain_b ;;
  C) chain_c ;;
  both) trap 'kill -INT $(jobs -p) 2>/dev/null; wait' INT TERM
        chain_a & { chain_b; chain_c; } & wait ;;
  collect) collect ;;
  save) save ;;
  restore) restore ;;
  *) echo "usage: bash scripts/paper-whole.sh [A|B|C|both|collect|save|restore]" >&2; exit 2 ;;
esac
