"""Blender-side tests: the same files run under bpy 4.5 (pytest) and Debian's Blender 3.4
(tests/blender/run_in_blender34.py). Each test starts from the factory file with the add-on registered."""
import pathlib
import subprocess
import sys

import bpy
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
_path = subprocess.run([str(ROOT / "tools" / "blender_path.sh")], check=True, capture_output=True, text=True)
_layout = pathlib.Path(_path.stdout.strip())
for p in (_layout / "python", _layout / "scripts" / "addons"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import pinvik  # noqa: E402

if not hasattr(bpy.types.Object, "pinvik"):
    pinvik.register()

ARTEFACTS = ROOT / "build" / "artefacts"


@pytest.fixture(autouse=True)
def factory_file():
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    yield


@pytest.fixture
def artefacts():
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    return ARTEFACTS


# bpy 4.5 as a module can deadlock in its exit handlers (GlobalState's delayed-close thread, seen
# here under gdb); once pytest has printed its summary, leave without running them.
_IN_MODULE = not bpy.app.binary_path
_status = {}


def pytest_sessionfinish(session, exitstatus):
    _status["code"] = int(exitstatus)


def pytest_unconfigure(config):
    if _IN_MODULE and "code" in _status:
        import os
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_status["code"])
