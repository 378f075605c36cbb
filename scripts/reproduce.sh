#!/usr/bin/env bash
# The committed results of docs/results/: the paper's experiments at 1M env steps, 3 seeds, on the
# native MuJoCo envs, as two sweeps that run side by side (one core each), then their figures and
# summary.md.
#
#   bash scripts/reproduce.sh                 # about 50 minutes on 2 cores
#   SEEDS=1-5 STEPS=5000000 OUT=sweeps/5m bash scripts/reproduce.sh
#
# - sweeps/paper-hopper:  Hopper-v5, VPG-K for K in 1, 10, 50, 100, and PPO (the value-steps figure);
# - sweeps/paper-walker-cheetah: Walker2d-v5 and HalfCheetah-v5, VPG-50 and PPO.
# The figures and summary.md go to $RESULTS (default docs/results), with each sweep's wall time
# in $RESULTS/commands.md.
#
# Stop it at any time (Ctrl-C: every run checkpoints) and run it again: `critic sweep` skips the
# finished runs and resumes the others.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
SEEDS=${SEEDS:-1-3}
STEPS=${STEPS:-1000000}
OUT=${OUT:-sweeps}
RESULTS=${RESULTS:-docs/results}
# CRITIC_BIN: a critic binary already built (else this builds one).
if [ -z "${CRITIC_BIN:-}" ]; then cargo build --release; fi
bin=${CRITIC_BIN:-"${CARGO_TARGET_DIR:-target}/release/critic"}

hopper=(sweep --envs Hopper --algos vpg:1,vpg:10,vpg:50,vpg:100,ppo --seeds "$SEEDS"
        --total-steps "$STEPS" --jobs 1 --no-plot --out "$OUT/paper-hopper")
others=(sweep --envs Walker2d,HalfCheetah --algos vpg:50,ppo --seeds "$SEEDS"
        --total-steps "$STEPS" --jobs 1 --no-plot --out "$OUT/paper-walker-cheetah")

timed() { # NAME ARGS...: runs critic ARGS, writing its wall time to $OUT/NAME.seconds
  local name=$1 start=$SECONDS; shift
  "$bin" "$@"
  echo $((SECONDS - start)) >"$OUT/$name.seconds"
}
commit=$(git rev-parse --short HEAD 2>/dev/null || echo '(no git)')
mkdir -p "$OUT" "$RESULTS"
trap 'kill -INT $(jobs -p) 2>/dev/null; wait' INT TERM
timed hopper "${hopper[@]}" &
timed walker-cheetah "${others[@]}" &
wait %1 && wait %2

"$bin" plot "$OUT/paper-hopper" "$OUT/paper-walker-cheetah" --out "$RESULTS"
{
  echo "# How these results were made"
  echo
  echo "critic at commit $commit, $(date -u +%Y-%m-%d), $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs))."
  echo
  echo "| command | wall time |"
  echo "|---|---|"
  echo "| \`critic ${hopper[*]}\` | $(cat "$OUT/hopper.seconds") s |"
  echo "| \`critic ${others[*]}\` | $(cat "$OUT/walker-cheetah.seconds") s |"
  echo "| \`critic plot $OUT/paper-hopper $OUT/paper-walker-cheetah --out $RESULTS\` | |"
  echo
  echo "The two sweeps ran at the same time, one run each at a time, one compute thread per run."
} >"$RESULTS/commands.md"
echo "results in $RESULTS (summary.md, figures, commands.md)"
