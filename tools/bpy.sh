#!/usr/bin/env bash
# Runs the Python of a Blender-as-a-module environment with the add-on from this checkout importable:
#   tools/bpy.sh VERSION [python args...]     VERSION: 4.5 (.venv), 5.0 (.venv-5.0), 5.3 (.venv-5.3)
#   tools/bpy.sh 5.3 script.py                in it: import bpy; import pinvik; pinvik.register()
#   tools/bpy.sh 5.0 -m pytest tests/blender
# pinvik_core is installed in each environment by `make build` (the wheel for its Python).
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
case "${1:-}" in
  4.5) venv=.venv ;;
  5.0) venv=.venv-5.0 ;;
  5.3) venv=.venv-5.3 ;;
  *) echo "usage: tools/bpy.sh 4.5|5.0|5.3 [python args...]" >&2; exit 2 ;;
esac
shift
py="$here/$venv/bin/python"
if [[ ! -x $py ]]; then
  echo "bpy.sh: $venv is missing; run 'make build' (tools/setup.sh says why it could not be made)" >&2
  exit 1
fi
mkdir -p "$here/build/blender/scripts/addons"
ln -sfn "$here/addon" "$here/build/blender/scripts/addons/pinvik"
export PYTHONPATH="$here/build/blender/scripts/addons${PYTHONPATH:+:$PYTHONPATH}"
exec "$py" "$@"
