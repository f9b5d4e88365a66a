#!/usr/bin/env bash
# Runs the system `blender` with the add-on from this checkout enabled and pinvik_core importable:
#   tools/blender.sh [blender args...]      e.g. tools/blender.sh -b scene.blend --python-exit-code 1 ...
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
root=$("$here/tools/blender_path.sh")
export BLENDER_USER_SCRIPTS="$root/scripts"
export PYTHONPATH="$root/python${PYTHONPATH:+:$PYTHONPATH}"
exec blender --addons pinvik "$@"
