#!/usr/bin/env bash
# Idempotent set-up, run by every make target:
#   (a) the Debian packages the build needs (apt-get as root, else print the command);
#   (b) .venv with the pinned tools from requirements.txt, reinstalled only when
#       requirements.txt changes (hash kept in .venv/.requirements.stamp).
set -euo pipefail
cd "$(dirname "$0")/.."

# blender (3.4) runs the add-on tests headless and, under xvfb, in a real window; Debian's Blender
# uses the system Python, which needs numpy and pytest of its own. bpy 4.5 wants the X11/GL libraries.
APT_PACKAGES=(build-essential cmake libeigen3-dev libgtest-dev liborocos-kdl-dev
              python3-venv python3-dev
              blender python3-numpy python3-pytest xvfb xauth
              libxrender1 libxxf86vm1 libxfixes3 libxi6 libxkbcommon0 libsm6 libgl1)
VENV=.venv
STAMP=$VENV/.requirements.stamp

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

# --- (b) Python virtual environment -------------------------------------------
if [[ ! -x $VENV/bin/python ]]; then
  echo "setup: creating $VENV with $(command -v python3) ($(python3 --version 2>&1))"
  python3 -m venv --clear "$VENV"
fi

want=$(sha256sum requirements.txt | cut -d' ' -f1)
have=$(cat "$STAMP" 2>/dev/null || true)
if [[ $want != "$have" ]]; then
  echo "setup: pip install -r requirements.txt into $VENV"
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r requirements.txt
  echo "$want" > "$STAMP"
fi
