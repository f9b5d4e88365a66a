#!/usr/bin/env bash
# Packs the add-on as a Blender 4.2+ extension zip: blender_manifest.toml and the add-on's files at the
# zip's root, and under wheels/ one pinvik_core wheel per Python Blender runs: cp311 (Blender 4.2-5.0)
# and cp313 (5.1+), the ones `make build` left in build/wheels, each listed in the manifest.
#   tools/package_extension.sh            -> dist/pinvik-<version>.zip
set -euo pipefail
cd "$(dirname "$0")/.."
version=$(sed -n 's/^version = "\(.*\)"/\1/p' blender_manifest.toml)
stage=build/extension
rm -rf "$stage" && mkdir -p "$stage/wheels" dist
tools/build_module.sh >&2
for abi in cp311 cp313; do
  wheel=$(ls build/wheels/pinvik_core-*-"$abi"-*.whl 2>/dev/null || true)
  if [[ -z $wheel ]]; then
    echo "package_extension: no $abi wheel in build/wheels; it needs the .venv-5.3 environment (Python 3.13)," >&2
    echo "  see tools/setup.sh" >&2
    exit 1
  fi
  grep -q "./wheels/$(basename "$wheel")" blender_manifest.toml || {
    echo "package_extension: blender_manifest.toml must list ./wheels/$(basename "$wheel")" >&2; exit 1; }
  cp "$wheel" "$stage/wheels/"
done
cp blender_manifest.toml LICENSE "$stage/"
cp addon/*.py "$stage/"
(cd "$stage" && rm -f "../../dist/pinvik-$version.zip" && python3 -m zipfile -c "../../dist/pinvik-$version.zip" ./*)
echo "dist/pinvik-$version.zip"
