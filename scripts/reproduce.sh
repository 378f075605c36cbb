#!/usr/bin/env bash
# Repeats the paper's comparison: VPG-50 and PPO on Gymnasium's MuJoCo tasks, several seeds,
# with the presets of configs/ (the paper's table and learning rates), then prints a summary.
#
#   bash scripts/reproduce.sh                          # Hopper Walker2d HalfCheetah, seeds 1-3
#   ENVS="Hopper" SEEDS="1 2" STEPS=1000000 bash scripts/reproduce.sh
#
# ENVS, ALGOS, SEEDS choose the runs; STEPS overrides each preset's total_steps (the paper: 5M for
# Hopper and Walker2d, 10M for HalfCheetah); OUT is the folder the runs go to (default runs/repro).
# A run whose folder already holds a progress.csv is skipped, so the script can be resumed.
# The summary is the mean return of the last 10 logged training iterations of each run.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
ENVS=${ENVS:-"Hopper Walker2d HalfCheetah"}
ALGOS=${ALGOS:-"vpg ppo"}
SEEDS=${SEEDS:-"1 2 3"}
OUT=${OUT:-runs/repro}

bash scripts/setup-python.sh
cargo build --release
for env in $ENVS; do
  for algo in $ALGOS; do
    for seed in $SEEDS; do
      dir="$OUT/$algo-$env-seed$seed"
      if [ -s "$dir/progress.csv" ]; then echo "skip $dir (exists)"; continue; fi
      steps=()
      [ -n "${STEPS:-}" ] && steps=(--total-steps "$STEPS")
      ./target/release/critic --algo "$algo" --env "$env" --seed "$seed" "${steps[@]}" --out "$dir"
    done
  done
done

printf '\n%-12s %-4s %s\n' env algo "final return per seed (mean of the last 10 iterations' episodes)"
for env in $ENVS; do
  for algo in $ALGOS; do
    line=""
    for seed in $SEEDS; do
      f="$OUT/$algo-$env-seed$seed/progress.csv"
      [ -s "$f" ] || continue
      r=$(awk -F, 'NR>1 && $4!="" {v[n++]=$4} END {s=0; k=0; for(i=n-10;i<n;i++) if(i>=0){s+=v[i];k++}; if(k) printf "%.1f", s/k; else print "-"}' "$f")
      line="$line $r"
    done
    printf '%-12s %-4s%s\n' "$env" "$algo" "$line"
  done
done
