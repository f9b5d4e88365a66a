"""The extension zip (`make package`) installs in Blender 4.5 as a user would install it, and works
with the solver from its own wheel."""
import json
import os
import subprocess
import sys

import bpy
import pytest

from conftest import ROOT

pytestmark = pytest.mark.skipif(bpy.app.version < (4, 2, 0) or bool(bpy.app.binary_path),
                                reason="extensions need Blender 4.2+; run in a fresh bpy 4.5 process")


def test_the_extension_zip_installs_enables_and_solves(tmp_path):
    packed = subprocess.run([str(ROOT / "tools" / "package_extension.sh")], cwd=ROOT, check=True,
                            capture_output=True, text=True)
    zip_path = ROOT / packed.stdout.strip().splitlines()[-1]
    out = tmp_path / "result.json"
    env = dict(os.environ, HOME=str(tmp_path), BLENDER_USER_RESOURCES=str(tmp_path / "resources"))
    run = subprocess.run([sys.executable, str(ROOT / "tests" / "blender" / "extension_install_script.py"),
                          str(zip_path), str(out)], env=env, capture_output=True, text=True, timeout=300)
    assert out.exists(), f"exit {run.returncode}:\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}"
    result = json.loads(out.read_text())
    assert result["install"] == ["FINISHED"] and result["enabled"] == ["bl_ext.user_default.pinvik"]
    assert result["registered"] and result["native_error"] is None
    assert str(tmp_path / "resources" / "extensions") in result["native_file"]  # the zip's wheel, not ours
    assert result["residual"] <= 1e-5
