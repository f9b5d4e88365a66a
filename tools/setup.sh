#!/usr/bin/env bash
# Idempotent set-up, run by every make target:
#   (a) the Debian packages the build needs (apt-get as root, else print the command);
#   (b) .venv (Python 3.11, bpy 4.5 and the build tools) from requirements.txt, .venv-5.0 (Python 3.11,
#       bpy 5.0) from requirements-bpy5.0.txt and .venv-5.3 (Python 3.13, bpy 5.3) from
#       requirements-bpy5.3.txt, each reinstalled only when its file changes (hash in <venv>/.requirements.stamp).
#       Python 3.13 is not a Debian 12 package: it is taken from PATH or pyenv; where there is none, the
#       5.3 environment is skipped with a message saying what to install.
set -euo pipefail
cd "$(dirname "$0")/.."

# blender (3.4) runs the add-on tests headless and, under xvfb, in a real window; Debian's Blender
# uses the system Python, which needs numpy and pytest of its own. bpy 4.5 wants the X11/GL libraries.
APT_PACKAGES=(build-essential cmake libeigen3-dev libgtest-dev liborocos-kdl-dev
              python3-venv python3-dev
              blender python3-numpy python3-pytest xvfb xauth
              libxrender1 libxxf86vm1 libxfixes3 libxi6 libxkbcommon0 libsm6 libgl1)
# make fuzz only (PINVIK_SETUP_FUZZ=1): clang and its libFuzzer and sanitizer runtimes.
if [[ ${PINVIK_SETUP_FUZZ:-} == 1 ]]; then APT_PACKAGES+=(clang-14 libclang-rt-14-dev); fi

# --- (a) Debian packages ------------------------------------------------------
if command -v dpkg-query >/dev/null 2>&1; then
  missing=()
  for pkg in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}\n' "$pkg" 2>/dev/null | grep -q '^install ok installed$' \
      || missing+=("$pkg")
  done
  if ((${#missing[@]})); then
    if [[ $(id -u) -eq 0 ]]; then
      echo "setup: apt-get install ${missing[*]}"
      export DEBIAN_FRONTEND=noninteractive
      apt-get update -qq >/dev/null
      apt-get install -y -qq "${missing[@]}" >/dev/null
    else
      echo "setup: missing Debian packages; install them with:" >&2
      echo "  sudo apt-get install -y ${missing[*]}" >&2
      exit 1
    fi
  fi
else
  echo "setup: no dpkg-query (not Debian?); assuming ${APT_PACKAGES[*]} are provided" >&2
fi

# --- (b) Python virtual environments -----------------------------------------
# make_venv DIR PYTHON REQUIREMENTS
make_venv() {
  local dir=$1 python=$2 req=$3 stamp=$1/.requirements.stamp want have
  if [[ ! -x $dir/bin/python ]]; then
    echo "setup: creating $dir with $python ($("$python" --version 2>&1))"
    "$python" -m venv --clear "$dir"
  fi
  want=$(sha256sum "$req" | cut -d' ' -f1)
  have=$(cat "$stamp" 2>/dev/null || true)
  if [[ $want != "$have" ]]; then
    echo "setup: pip install -r $req into $dir"
    "$dir/bin/python" -m pip install -q --disable-pip-version-check -r "$req"
    echo "$want" > "$stamp"
  fi
}

# A Python X.Y that runs: on PATH (a pyenv shim may exist without its version being active), else
# the newest pyenv install of it.
find_python() {
  local want=$1 p
  for p in "$(command -v "python$want" || true)" \
           $(ls -d "${PYENV_ROOT:-$HOME/.pyenv}"/versions/"$want".*/bin/python"$want" 2>/dev/null | sort -rV); do
    [[ -n $p ]] && "$p" -c 'import sys, venv' >/dev/null 2>&1 && { echo "$p"; return 0; }
  done
  return 1
}

make_venv .venv python3 requirements.txt
make_venv .venv-5.0 "$(find_python 3.11 || echo python3)" requirements-bpy5.0.txt
if py313=$(find_python 3.13); then
  make_venv .venv-5.3 "$py313" requirements-bpy5.3.txt
else
  echo "setup: no Python 3.13 found (on PATH or under pyenv), so Blender 5.3 (bpy 5.3, Python 3.13) is" >&2
  echo "       skipped: its tests, the cp313 wheel and 'make package'. Install one, e.g. 'pyenv install 3.13'," >&2
  echo "       and run make again." >&2
fi
