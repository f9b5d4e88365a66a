#!/usr/bin/env bash
# Lays out build/blender/: scripts/addons/pinvik -> addon/ (for --addons and BLENDER_USER_SCRIPTS) and
# python/pinvik_core*.so -> the module `make build` installed, so any Blender 3.11 Python finds both.
set -euo pipefail
cd "$(dirname "$0")/.."
root=build/blender
mkdir -p "$root/scripts/addons" "$root/python"
ln -sfn "$PWD/addon" "$root/scripts/addons/pinvik"
so=$(ls .venv/lib/python3*/site-packages/pinvik_core*.so 2>/dev/null | head -n1 || true)
if [[ -z $so ]]; then
  echo "blender_path: pinvik_core is not built; run 'make build'" >&2
  exit 1
fi
rm -f "$root"/python/pinvik_core*
ln -sfn "$PWD/$so" "$root/python/$(basename "$so")"
ln -sfn "$PWD/native/python/pinvik_core.pyi" "$root/python/pinvik_core.pyi"
echo "$PWD/$root"
