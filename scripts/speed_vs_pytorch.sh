#!/usr/bin/env bash
# critic against a CleanRL-style PyTorch loop (scripts/pytorch_baseline.py) on the same env stack,
# whole process wall time, in alternating rounds; prints each run and the medians' ratio.
#
# Usage: bash scripts/speed_vs_pytorch.sh [ROUNDS]        (default 3 rounds)
#   ENV    task (default Hopper-v5); STEPS env steps per run (default 100352 = 49 x 2048)
#   ALGOS  which comparisons (default "vpg ppo")
#   CRITIC_BIN  a critic binary to use instead of building one
#   TORCH_VENV  a venv with torch and requirements.txt (default .venv-torch; made when missing:
#          python3 -m venv .venv-torch && .venv-torch/bin/pip install torch==2.15.0 -r requirements.txt)
# Not part of the test suite (it downloads PyTorch).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
rounds="${1:-3}"
env="${ENV:-Hopper-v5}"
steps="${STEPS:-100352}"
algos="${ALGOS:-vpg ppo}"
torch_venv="${TORCH_VENV:-$root/.venv-torch}"
if [ ! -x "$torch_venv/bin/python" ] || ! "$torch_venv/bin/python" -c "import torch, gymnasium" 2>/dev/null; then
    echo "speed_vs_pytorch: making $torch_venv with torch 2.15.0 and requirements.txt"
    python3 -m venv "$torch_venv"
    "$torch_venv/bin/pip" install --quiet torch==2.15.0 -r requirements.txt
fi
bash scripts/setup-python.sh >/dev/null
critic="${CRITIC_BIN:-}"
if [ -z "$critic" ]; then
    cargo build --release --quiet
    critic="${CARGO_TARGET_DIR:-target}/release/critic"
fi
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

# Wall seconds of a command.
seconds() {
    local start end
    start=$(date +%s.%N)
    "$@" >"$tmp/last.log" 2>&1 || { cat "$tmp/last.log" >&2; exit 1; }
    end=$(date +%s.%N)
    awk "BEGIN { print $end - $start }"
}
median() { sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}'; }

for algo in $algos; do
    case "$algo" in
        vpg) critic_args=(--algo vpg --value-steps 50); torch_args=(--algo vpg --value-steps 50) ;;
        ppo) critic_args=(--algo ppo); torch_args=(--algo ppo) ;;
        *) echo "unknown algo $algo" >&2; exit 2 ;;
    esac
    : >"$tmp/critic.$algo"
    : >"$tmp/torch.$algo"
    for r in $(seq "$rounds"); do
        rm -rf "$tmp/run"
        c=$(seconds "$critic" "${critic_args[@]}" --env "$env" --seed "$r" --total-steps "$steps" --out "$tmp/run")
        t=$(seconds "$torch_venv/bin/python" scripts/pytorch_baseline.py "${torch_args[@]}" --env "$env" --seed "$r" --total-steps "$steps")
        echo "$c" >>"$tmp/critic.$algo"
        echo "$t" >>"$tmp/torch.$algo"
        printf '%s round %s: critic %.1f s, pytorch %.1f s\n' "$algo" "$r" "$c" "$t"
    done
    cm=$(median <"$tmp/critic.$algo")
    tm=$(median <"$tmp/torch.$algo")
    printf '%s on %s, %s steps, median of %s: critic %.1f s, pytorch %.1f s, ratio %.2fx\n' \
        "$algo" "$env" "$steps" "$rounds" "$cm" "$tm" "$(awk "BEGIN { print $tm / $cm }")"
done
