#!/usr/bin/env bash
# Creates the Python venv critic's Gymnasium adapter uses, with the pinned packages of
# requirements.txt. Idempotent: when the venv already has every pinned version it does nothing,
# so CI can run it on every build.
#
# Usage: bash scripts/setup-python.sh [VENV_DIR]      (from any directory)
#   VENV_DIR  where to put the venv (relative to the current directory); default: $CRITIC_VENV,
#             else .venv in the repository root.
#   PYTHON    the interpreter that makes the venv (default python3). critic embeds the libpython
#             it was built against, so this must be the same major.minor version.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${1:-${CRITIC_VENV:-$root/.venv}}"
case "$venv" in
    /*) ;;
    *) venv="$PWD/$venv" ;;
esac
cd "$root"
requirements="$root/requirements.txt"
python="${PYTHON:-python3}"

# Exits 0 when the venv's python has every `name==version` of requirements.txt.
has_pins() {
    "$venv/bin/python" - "$requirements" <<'EOF'
import sys
from importlib import metadata

missing = []
for line in open(sys.argv[1]):
    line = line.split("#", 1)[0].strip()
    if not line:
        continue
    name, _, version = line.partition("==")
    name = name.split("[", 1)[0].strip()
    try:
        found = metadata.version(name)
    except metadata.PackageNotFoundError:
        found = None
    if found != version.strip():
        missing.append(f"{name}=={version.strip()} (found {found})")
if missing:
    print("setup-python: to install: " + ", ".join(missing))
    sys.exit(1)
EOF
}

if [ -x "$venv/bin/python" ] && has_pins; then
    echo "setup-python: $venv already has the pinned packages ($("$venv/bin/python" --version))"
    exit 0
fi

if [ ! -x "$venv/bin/python" ]; then
    if ! command -v "$python" >/dev/null 2>&1; then
        echo "setup-python: $python not found; install Python 3 (with its venv module) or set" \
            "PYTHON to an interpreter" >&2
        exit 1
    fi
    echo "setup-python: creating $venv with $("$python" --version 2>&1)"
    "$python" -m venv "$venv"
fi

echo "setup-python: installing requirements.txt into $venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$requirements"
has_pins
if [ "$venv" = "$root/.venv" ]; then
    echo "setup-python: done ($("$venv/bin/python" --version)); critic finds $venv by itself"
else
    echo "setup-python: done ($("$venv/bin/python" --version)); point critic to it with" \
        "--python-venv $venv or CRITIC_VENV=$venv"
fi
