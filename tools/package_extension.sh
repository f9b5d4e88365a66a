#!/usr/bin/env bash
# Packs the add-on as a Blender 4.2+ extension zip: blender_manifest.toml and the add-on's files at the
# zip's root, the pinvik_core wheel (built here for this platform) under wheels/, as the manifest lists.
#   tools/package_extension.sh            -> dist/pinvik-<version>.zip
set -euo pipefail
cd "$(dirname "$0")/.."
version=$(sed -n 's/^version = "\(.*\)"/\1/p' blender_manifest.toml)
stage=build/extension
rm -rf "$stage" && mkdir -p "$stage/wheels" dist
# The same build directory as `make build`, so only what changed compiles again.
.venv/bin/python -m pip wheel -q --no-build-isolation --no-deps --config-settings=build-dir=build/py -w "$stage/wheels" .
wheel=$(basename "$(ls "$stage"/wheels/pinvik_core-*.whl)")
grep -q "./wheels/$wheel" blender_manifest.toml || {
  echo "package_extension: blender_manifest.toml must list ./wheels/$wheel" >&2; exit 1; }
cp blender_manifest.toml LICENSE "$stage/"
cp addon/*.py "$stage/"
(cd "$stage" && rm -f "../../dist/pinvik-$version.zip" && python3 -m zipfile -c "../../dist/pinvik-$version.zip" ./*)
echo "dist/pinvik-$version.zip"
