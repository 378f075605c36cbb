#!/usr/bin/env bash
# Checks that the committed results regenerate from the repository alone, byte for byte: for
# each study folder under docs/results with its run data (runs/, as scripts/collect-results.sh
# writes it), `critic plot STUDY/runs` into a temporary folder, then `cmp` of every figure (PNG,
# SVG) and summary.md with the committed ones. A folder of figures without run data is skipped,
# saying so (docs/results itself: the 1M runs behind its figures were not kept).
#
#   bash scripts/check-results.sh
#
# RESULTS: the folder to check (default docs/results). CRITIC_BIN: the critic binary (default:
# $CARGO_TARGET_DIR/release/critic, else target/release/critic). Exits 1 on a difference.
set -euo pipefail
shopt -s nullglob
cd "$(dirname "${BASH_SOURCE[0]}")/.."
results=${RESULTS:-docs/results}
bin=${CRITIC_BIN:-"${CARGO_TARGET_DIR:-target}/release/critic"}
[ -x "$bin" ] || {
  echo "check-results.sh: no critic binary at $bin; build it (cargo build --release) or set CRITIC_BIN" >&2
  exit 2
}
[ -d "$results" ] || { echo "check-results.sh: no folder $results" >&2; exit 2; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
failed=0 checked=0
for dir in "$results" "$results"/*/; do
  dir=${dir%/}
  outputs=$(find "$dir" -maxdepth 1 -type f \( -name '*.png' -o -name '*.svg' -o -name summary.md \) | sort)
  [ -n "$outputs" ] || continue
  if [ ! -d "$dir/runs" ]; then
    echo "check-results.sh: skipping $dir: it has figures but no run data (runs/) to make them from"
    continue
  fi
  out="$tmp/$checked"
  if ! log=$("$bin" plot "$dir/runs" --out "$out" 2>&1); then
    echo "check-results.sh: critic plot $dir/runs failed:" >&2
    echo "$log" >&2
    failed=1
    continue
  fi
  for made in "$out"/*; do
    name=$(basename "$made")
    if [ ! -f "$dir/$name" ]; then
      echo "check-results.sh: critic plot $dir/runs draws $name, which $dir lacks" >&2
      failed=1
    elif ! cmp -s "$made" "$dir/$name"; then
      echo "check-results.sh: $dir/$name is not what critic plot makes of $dir/runs ($(cmp "$made" "$dir/$name" 2>&1 | head -n1))" >&2
      failed=1
    fi
  done
  for committed in $outputs; do
    if [ ! -f "$out/$(basename "$committed")" ]; then
      echo "check-results.sh: $committed is committed but critic plot $dir/runs does not draw it" >&2
      failed=1
    fi
  done
  checked=$((checked + 1))
  echo "check-results.sh: $dir: $(echo "$outputs" | wc -l) files compared"
done
if [ "$failed" != 0 ]; then
  echo "check-results.sh: the committed results differ from what their runs make; regenerate with" \
    "\`critic plot STUDY/runs --out STUDY\` (or scripts/collect-results.sh) and commit, or find what changed the output" >&2
  exit 1
fi
echo "check-results.sh: $checked study folders regenerate byte for byte"
