#!/usr/bin/env bash
# Repeats the paper's comparison: VPG-50 and PPO on Gymnasium's MuJoCo tasks, several seeds,
# with the presets of configs/ (the paper's table and learning rates), then prints a summary.
#
#   bash scripts/reproduce.sh                          # Hopper Walker2d HalfCheetah, seeds 1-3
#   ENVS="Hopper" SEEDS="1 2" STEPS=1000000 bash scripts/reproduce.sh
#
# ENVS, ALGOS, SEEDS choose the runs; STEPS overrides each preset's total_steps (the paper: 5M for
# Hopper and Walker2d, 10M for HalfCheetah); OUT is the folder the runs go to (default runs/repro),
# one run folder per run, OUT/ALGO-ENV-seedSEED.
#
# The script can be stopped and run again at any time. A run whose status.json says "finished"
# is skipped (or, with a STEPS larger than the run's total_steps, extended with
# `critic --resume DIR --total-steps STEPS`); a run folder that exists but is not finished
# (stopped, failed, or killed) is continued with `critic --resume DIR`, exactly where its latest
# checkpoint left it; a missing one is started. Ctrl-C (or SIGTERM) stops the current run after
# a checkpoint (critic exits 130) and then stops the script. A run that fails is reported and the
# script goes on with the next; it exits 1 at the end if any failed.
#
# The summary is the mean return of the last 10 logged training iterations of each finished run;
# runs that are not finished are shown as "unfinished", never summarised.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
ENVS=${ENVS:-"Hopper Walker2d HalfCheetah"}
ALGOS=${ALGOS:-"vpg ppo"}
SEEDS=${SEEDS:-"1 2 3"}
OUT=${OUT:-runs/repro}

# `FIELD` of DIR/status.json ("" when there is none or it cannot be read).
status_field() {
  python3 -c 'import json, sys
try:
    print(json.load(open(sys.argv[1]))[sys.argv[2]])
except Exception:
    pass' "$1/status.json" "$2"
}

# Whether DIR was written by a critic older than status.json (rows but no status): such a
# folder cannot be resumed (--resume would start it again from scratch), so it is left alone.
is_legacy() {
  [ ! -e "$1/status.json" ] && [ -f "$1/progress.csv" ] && [ "$(wc -l <"$1/progress.csv")" -gt 1 ]
}

bash scripts/setup-python.sh
cargo build --release
failed=()
for env in $ENVS; do
  for algo in $ALGOS; do
    for seed in $SEEDS; do
      dir="$OUT/$algo-$env-seed$seed"
      steps=()
      [ -n "${STEPS:-}" ] && steps=(--total-steps "$STEPS")
      state=""
      [ -d "$dir" ] && state=$(status_field "$dir" state)
      if [ "$state" = finished ]; then
        total=$(status_field "$dir" total_steps)
        if [ -z "${STEPS:-}" ] || [ "$STEPS" -le "${total:-0}" ]; then
          echo "skip $dir (finished)"
          continue
        fi
        echo "extend $dir (finished at total_steps = $total) to $STEPS steps"
        cmd=(./target/release/critic --resume "$dir" "${steps[@]}")
      elif [ -d "$dir" ] && is_legacy "$dir"; then
        echo "skip $dir (written by an older critic, without status.json; move it away to rerun)"
        continue
      elif [ -f "$dir/config.toml" ]; then
        echo "resume $dir (${state:-no status})"
        cmd=(./target/release/critic --resume "$dir" "${steps[@]}")
      else
        cmd=(./target/release/critic --algo "$algo" --env "$env" --seed "$seed" "${steps[@]}" --out "$dir")
      fi
      rc=0
      "${cmd[@]}" || rc=$?
      if [ "$rc" -eq 130 ]; then
        echo "reproduce.sh: stopped by a signal; $dir holds a checkpoint. Run the script again to resume." >&2
        exit 130
      elif [ "$rc" -ne 0 ]; then
        echo "reproduce.sh: $dir failed (exit $rc; see its status.json); going on with the next run" >&2
        failed+=("$dir")
      fi
    done
  done
done

printf '\n%-12s %-4s %s\n' env algo "final return per seed (mean of the last 10 iterations' episodes)"
for env in $ENVS; do
  for algo in $ALGOS; do
    line=""
    for seed in $SEEDS; do
      dir="$OUT/$algo-$env-seed$seed"
      if [ ! -d "$dir" ]; then
        r="-"
      elif [ "$(status_field "$dir" state)" != finished ]; then
        r="unfinished"
      else
        r=$(awk -F, 'NR>1 && $4!="" {v[n++]=$4} END {s=0; k=0; for(i=n-10;i<n;i++) if(i>=0){s+=v[i];k++}; if(k) printf "%.1f", s/k; else print "-"}' "$dir/progress.csv")
      fi
      line="$line $r"
    done
    printf '%-12s %-4s%s\n' "$env" "$algo" "$line"
  done
done

if [ ${#failed[@]} -gt 0 ]; then
  echo "reproduce.sh: ${#failed[@]} run(s) failed: ${failed[*]}" >&2
  exit 1
fi
