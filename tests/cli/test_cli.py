"""The headless command line (addon/cli.py) under Debian's Blender 3.4: exit codes, messages, outputs."""
import json
import pathlib
import shutil
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BLENDER = [str(ROOT / "tools" / "blender.sh"), "-b"]
pytestmark = pytest.mark.skipif(shutil.which("blender") is None, reason="needs Debian's blender")


def run(*args, blend=None, timeout=180):
    cmd = BLENDER + ([str(blend)] if blend else []) + ["--python-exit-code", "1", "--python",
                                                        str(ROOT / "addon" / "cli.py"), "--", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "scene.blend"
    subprocess.run(BLENDER + ["--factory-startup", "--python-exit-code", "1", "--python",
                              str(ROOT / "tools" / "demo_scene.py"), "--", str(path), "60"],
                   check=True, capture_output=True, timeout=180, cwd=ROOT)
    return path


def test_help_exits_zero():
    r = run("--help")
    assert r.returncode == 0 and "--armature" in r.stdout


@pytest.mark.parametrize("args, text", [
    ((), "the following arguments are required: --armature"),
    (("--armature", "Body", "--frames", "9-3"), "argument --frames: '9-3': the end frame comes before the start"),
    (("--armature", "Body", "--frames", "x"), "argument --frames: 'x' is not a frame range"),
    (("--armature", "Body", "--step", "0"), "argument --step: must be >= 1"),
    (("--armature", "Body", "--max-error", "-1"), "argument --max-error: must be > 0"),
    (("--armature", "Body", "--source", "bones"), "argument --source: invalid choice"),
    (("--armature", "Body", "--bake-from", "rest"), "argument --bake-from: invalid choice"),
    (("--armature", "Body", "--files", "nowhere.blend", "--output-dir", "x"), "no such file 'nowhere.blend'"),
])
def test_bad_arguments_exit_two_and_name_the_argument(scene, args, text):
    r = run(*args, blend=scene)
    assert r.returncode == 2, r.stderr
    assert text in r.stderr and "Traceback" not in r.stderr


def test_output_over_the_input_is_refused_and_the_input_kept(scene):
    before = scene.read_bytes()
    r = run("--armature", "Body", "--frames", "1-5", "--report", scene, blend=scene)
    assert r.returncode == 2 and "argument --report" in r.stderr and "is the same file as the input" in r.stderr
    assert scene.read_bytes() == before


def test_missing_armature_is_one_line_and_exit_one(scene):
    r = run("--armature", "Nobody", blend=scene)
    assert r.returncode == 1
    assert "pinvik: error: No object named 'Nobody'" in r.stderr and "Traceback" not in r.stderr


def test_bake_writes_blend_report_and_plot_that_agree(scene, tmp_path):
    out, report, plot = tmp_path / "baked.blend", tmp_path / "report.json", tmp_path / "report.svg"
    r = run("--armature", "Body", "--frames", "1-60", "--output", out, "--report", report, "--plot", plot,
            blend=scene)
    assert r.returncode == 0, r.stderr
    assert "baking 100%" in r.stderr
    data = json.loads(report.read_text())
    assert data["summary"]["frames"] == 60 and data["summary"]["frames_not_converged"] == 0
    residuals = np.array(data["residuals"])
    assert residuals.shape == (60, 5) and residuals.max() <= 1e-5
    assert data["summary"]["max_residual"] == pytest.approx(residuals.max())
    assert plot.stat().st_size > 1000 and plot.read_text().startswith("<svg")
    # Measure the baked file in another Blender: the report's numbers are what the keys give.
    check = tmp_path / "measure.py"
    check.write_text(
        "import bpy, json, sys\n"
        "rig = bpy.data.objects['Body']\n"
        "out = []\n"
        "for f in range(1, 61):\n"
        "    bpy.context.scene.frame_set(f)\n"
        "    row = []\n"
        "    for t in rig.pinvik.targets:\n"
        "        tail = rig.matrix_world @ rig.pose.bones[t.bone].tail\n"
        "        row.append((tail - t.goal.matrix_world.translation).length)\n"
        "    out.append(row)\n"
        f"json.dump(out, open({str(tmp_path / 'measured.json')!r}, 'w'))\n")
    subprocess.run(BLENDER + [str(out), "--python-exit-code", "1", "--python", str(check)],
                   check=True, capture_output=True, timeout=180, cwd=ROOT)
    measured = np.array(json.loads((tmp_path / "measured.json").read_text()))
    np.testing.assert_allclose(measured, residuals, atol=2e-6)


def test_bake_from_chooses_where_each_frame_starts_and_leaves_the_setting(scene, tmp_path):
    """--bake-from previous goes on from the frame before (fewer steps on the demo's body than from the
    keyed pose, the armature's default); the file's Bake From setting is not changed by it."""
    steps = {}
    for start in ("pose", "previous"):
        out, report = tmp_path / f"{start}.blend", tmp_path / f"{start}.json"
        r = run("--armature", "Body", "--frames", "1-30", "--bake-from", start, "--output", out, "--report", report,
                blend=scene)
        assert r.returncode == 0, r.stderr
        steps[start] = np.array(json.loads(report.read_text())["iterations"])
    assert steps["previous"].sum() < steps["pose"].sum()
    check = tmp_path / "setting.py"
    check.write_text(f"import bpy\nopen({str(tmp_path / 'setting.txt')!r}, 'w').write(bpy.data.objects['Body'].pinvik.bake_start)\n")
    subprocess.run(BLENDER + [str(tmp_path / "previous.blend"), "--python-exit-code", "1", "--python", str(check)],
                   check=True, capture_output=True, timeout=180, cwd=ROOT)
    assert (tmp_path / "setting.txt").read_text() == "POSE"


def test_batch_over_files(scene, tmp_path):
    second = tmp_path / "second.blend"
    shutil.copy(scene, second)
    r = run("--armature", "Body", "--frames", "1-20", "--files", scene, second, "--output-dir", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    for stem in ("scene", "second"):
        assert (tmp_path / "out" / f"{stem}.baked.blend").exists()
        assert json.loads((tmp_path / "out" / f"{stem}.report.json").read_text())["summary"]["frames"] == 20
