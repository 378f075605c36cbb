#!/usr/bin/env bash
# Creates the Python venv critic's Gymnasium adapter uses, with the pinned packages of
# requirements.txt. Idempotent: when the venv already has every pinned version it does nothing,
# so CI can run it on every build.
#
# Also makes sure a headless OpenGL library is there for videos of MuJoCo envs (EGL, or else
# OSMesa): when neither is, and apt-get exists and we are root, installs Debian's EGL packages;
# otherwise prints one line. Never fails because of it.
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

# Whether the dynamic linker knows a library matching the regex $1.
has_lib() {
    local ldconfig
    ldconfig="$(command -v ldconfig || echo /sbin/ldconfig)"
    "$ldconfig" -p 2>/dev/null | grep -Eq "$1"
}

# MuJoCo renders videos headless with EGL (libEGL.so.1, a vendor such as Mesa's libEGL_mesa.so.0
# or NVIDIA's, and libOpenGL.so.0 or libGL.so.1) or OSMesa (libOSMesa.so). Only for Linux.
ensure_headless_gl() {
    [ "$(uname -s)" = Linux ] || return 0
    have_egl() {
        has_lib 'libEGL\.so\.1 ' && has_lib 'libEGL_(mesa|nvidia)\.so' &&
            has_lib 'lib(OpenGL\.so\.0|GL\.so\.1) '
    }
    if have_egl || has_lib 'libOSMesa\.so'; then
        return 0
    fi
    local packages="libegl1 libegl-mesa0 libopengl0"
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        echo "setup-python: installing $packages (headless OpenGL, for videos of MuJoCo envs)"
        # shellcheck disable=SC2086
        if DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
            $packages >/dev/null 2>&1 ||
            { apt-get update -qq >/dev/null 2>&1 &&
                DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
                    $packages >/dev/null 2>&1; }; then
            have_egl && return 0
        fi
        echo "setup-python: could not install $packages; videos of MuJoCo envs need EGL" \
            "(or libosmesa6 with MUJOCO_GL=osmesa); training is not affected"
    else
        echo "setup-python: videos of MuJoCo envs need headless OpenGL: install $packages" \
            "(Debian/Ubuntu) or libosmesa6 (then MUJOCO_GL=osmesa); training is not affected"
    fi
}

# The native MuJoCo envs link the pinned wheel's libmujoco (no second MuJoCo): mujoco-rs finds
# it through MUJOCO_DYNAMIC_LINK_DIR, which .cargo/config.toml points at $venv/mujoco-lib.
# The wheel ships only libmujoco.so.X.Y.Z, so that folder holds the libmujoco.so link the
# linker looks for.
link_mujoco() {
    local lib
    lib="$(ls "$venv"/lib/python3*/site-packages/mujoco/libmujoco.so.* 2>/dev/null | head -n 1)"
    if [ -z "$lib" ]; then
        echo "setup-python: no libmujoco.so.* in the venv's mujoco package" >&2
        exit 1
    fi
    mkdir -p "$venv/mujoco-lib"
    ln -sfn "$lib" "$venv/mujoco-lib/libmujoco.so"
}

if [ -x "$venv/bin/python" ] && has_pins; then
    echo "setup-python: $venv already has the pinned packages ($("$venv/bin/python" --version))"
    link_mujoco
    ensure_headless_gl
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
link_mujoco
ensure_headless_gl
if [ "$venv" = "$root/.venv" ]; then
    echo "setup-python: done ($("$venv/bin/python" --version)); critic finds $venv by itself"
else
    echo "setup-python: done ($("$venv/bin/python" --version)); point critic to it with" \
        "--python-venv $venv or CRITIC_VENV=$venv"
fi
