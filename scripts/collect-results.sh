#!/usr/bin/env bash
# Copies the finished runs of sweep folders into a study folder under docs/results, then draws
# the study's figures and summary.md from the copy, so that the repository alone regenerates
# them (scripts/check-results.sh checks that it does, byte for byte).
#
#   bash scripts/collect-results.sh ~/long/lr-hopper-1m-* --into docs/results/lr-hopper-1m
#
# Each finished run (its status.json says `finished`) becomes INTO/runs/SWEEP/RUN/ with its
# config.toml and its progress.csv compressed (progress.csv.gz, `gzip -9n`: the same bytes for
# the same file); no checkpoints, weights, events files or logs. Runs not finished are named
# and left out. Run it again once more have finished: it replaces INTO/runs/SWEEP for each
# SWEEP given. The figures are `critic plot INTO/runs --out INTO`, with plot's defaults; with
# no finished run at all, nothing is drawn (and no empty INTO is left).
#
# CRITIC_BIN: the critic binary (default: $CARGO_TARGET_DIR/release/critic, else
# target/release/critic, as `cargo build --release` leaves it).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
usage="usage: bash scripts/collect-results.sh SWEEP... --into docs/results/NAME"
sweeps=() into=
while [ $# -gt 0 ]; do
  case "$1" in
    --into) into=${2:?$usage}; shift 2 ;;
    --into=*) into=${1#--into=}; shift ;;
    -h|--help) echo "$usage"; exit 0 ;;
    *) sweeps+=("$1"); shift ;;
  esac
done
[ -n "$into" ] && [ ${#sweeps[@]} -gt 0 ] || { echo "$usage" >&2; exit 2; }
bin=${CRITIC_BIN:-"${CARGO_TARGET_DIR:-target}/release/critic"}
[ -x "$bin" ] || {
  echo "collect-results.sh: no critic binary at $bin; build it (cargo build --release) or set CRITIC_BIN" >&2
  exit 2
}
names=()
for sweep in "${sweeps[@]}"; do
  [ -d "$sweep/runs" ] || {
    echo "collect-results.sh: $sweep is not a sweep folder (no runs/ in it)" >&2
    exit 2
  }
  name=$(basename "$(cd "$sweep" && pwd)")
  for n in "${names[@]}"; do
    [ "$n" != "$name" ] || {
      echo "collect-results.sh: two sweeps are called $name; rename one (its folder name is its name under $into/runs)" >&2
      exit 2
    }
  done
  names+=("$name")
done

mkdir -p "$into/runs"
for i in "${!sweeps[@]}"; do
  sweep=${sweeps[$i]} name=${names[$i]}
  staged="$into/runs/.$name.tmp"
  rm -rf "$staged"
  mkdir -p "$staged"
  copied=0 left=()
  for run in "$sweep"/runs/*/; do
    run=${run%/}
    [ -f "$run/config.toml" ] || continue
    if ! grep -Eq '"state": *"finished"' "$run/status.json" 2>/dev/null || [ ! -f "$run/progress.csv" ]; then
      left+=("$(basename "$run")")
      continue
    fi
    dest="$staged/$(basename "$run")"
    mkdir -p "$dest"
    cp "$run/config.toml" "$dest/config.toml"
    gzip -9nc "$run/progress.csv" >"$dest/progress.csv.gz"
    copied=$((copied + 1))
  done
  rm -rf "${into:?}/runs/$name"
  if [ "$copied" -gt 0 ]; then mv "$staged" "$into/runs/$name"; else rm -rf "$staged"; fi
  echo "collect-results.sh: $sweep: copied $copied finished runs into $into/runs/$name"
  if [ ${#left[@]} -gt 0 ]; then
    echo "collect-results.sh: $sweep: left out ${#left[@]} runs that have not finished: ${left[*]}"
  fi
done
if [ -z "$(ls -A "$into/runs")" ]; then
  # Nothing finished yet: no study folder to draw (and none left behind, empty).
  rmdir "$into/runs" && rmdir "$into" 2>/dev/null || true
  echo "collect-results.sh: no finished runs for $into yet; nothing drawn"
  exit 0
fi
"$bin" plot "$into/runs" --out "$into"
