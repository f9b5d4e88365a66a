#!/usr/bin/env bash
# Builds one pinvik_core wheel per Python ABI into build/wheels/ and installs it into each environment:
#   cp311 (built with .venv): .venv (bpy 4.5), .venv-5.0 (bpy 5.0) and, through build/blender/python,
#         Debian's Blender 3.4 and every Blender 4.2-5.0;
#   cp313 (built with .venv-5.3, when it exists): .venv-5.3 (bpy 5.3) and every Blender 5.1+.
# Each ABI builds incrementally in build/py-<abi>; nothing is done when the sources are unchanged
# (their hash is kept beside each wheel and in each environment).
set -euo pipefail
cd "$(dirname "$0")/.."
hash=$( (ls CMakeLists.txt pyproject.toml native/src/* native/python/* native/include/pinvik/*; \
         cat CMakeLists.txt pyproject.toml native/src/* native/python/* native/include/pinvik/*) | sha256sum | cut -c1-16)
mkdir -p build/wheels

# wheel BUILD_VENV ABI: the wheel's path, built when missing or stale.
wheel() {
  local venv=$1 abi=$2 stamp=build/wheels/.$2.hash
  if [[ $(cat "$stamp" 2>/dev/null) != "$hash" ]] || ! ls build/wheels/pinvik_core-*-"$abi"-*.whl >/dev/null 2>&1; then
    echo "build: pinvik_core $abi wheel (build/py-$abi)" >&2
    rm -f build/wheels/pinvik_core-*-"$abi"-*.whl
    "$venv/bin/python" -m pip wheel -q --no-build-isolation --no-deps --config-settings=build-dir="build/py-$abi" \
        -w build/wheels . >&2
    echo "$hash" > "$stamp"
  fi
  ls build/wheels/pinvik_core-*-"$abi"-*.whl
}

# install VENV WHEEL: into the environment unless it has this build already.
install() {
  local venv=$1 whl=$2 stamp=$1/.pinvik_core.stamp
  [[ $(cat "$stamp" 2>/dev/null) == "$hash" ]] && return 0
  echo "build: $(basename "$whl") -> $venv"
  "$venv/bin/python" -m pip install -q --no-deps --force-reinstall "$whl"
  echo "$hash" > "$stamp"
}

cp311=$(wheel .venv cp311)
install .venv "$cp311"
[[ -x .venv-5.0/bin/python ]] && install .venv-5.0 "$cp311"
if [[ -x .venv-5.3/bin/python ]]; then
  install .venv-5.3 "$(wheel .venv-5.3 cp313)"
fi
exit 0
