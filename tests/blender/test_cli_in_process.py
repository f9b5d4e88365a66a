"""The command line's main() inside this Blender (under bpy 4.5, 5.0 and 5.3 as well as 3.4), called as
`blender -b --python addon/cli.py -- ARGS` calls it: exit codes, messages, report, plot and baked file.
tests/cli runs the same command line as a real `blender -b` 3.4 process."""
import json
import sys

import bpy
import numpy as np
import pytest

from conftest import ROOT
from pinvik import cli

sys.path.insert(0, str(ROOT / "tools"))
import demo_scene  # noqa: E402

FRAMES = 30


@pytest.fixture
def scene(tmp_path):
    path = tmp_path / "scene.blend"
    demo_scene.build(str(path), FRAMES)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    return path


def effector_errors(frames):
    rig = bpy.data.objects["Body"]
    out = []
    for f in frames:
        bpy.context.scene.frame_set(f)
        out.append([(rig.matrix_world @ rig.pose.bones[t.bone].tail - t.goal.matrix_world.translation).length
                    for t in rig.pinvik.targets])
    return np.array(out)


def test_bake_writes_what_the_report_says(scene, tmp_path, capsys):
    out, report, plot = tmp_path / "baked.blend", tmp_path / "report.json", tmp_path / "report.svg"
    code = cli.main(["--armature", "Body", "--frames", f"1-{FRAMES}", "--output", str(out), "--report", str(report),
                     "--plot", str(plot)])
    assert code == 0
    captured = capsys.readouterr()
    assert "baking 100%" in captured.err and "frames_not_converged: 0" in captured.out
    data = json.loads(report.read_text())
    residuals = np.array(data["residuals"])
    assert data["summary"]["frames"] == FRAMES and residuals.shape == (FRAMES, 5) and residuals.max() <= 1e-5
    picture = plot.read_text()  # the SVG names each effector, labels both axes and marks the tolerance
    assert picture.startswith("<svg") and picture.rstrip().endswith("</svg>")
    for text in [*data["targets"], "frame", "residual (armature units, log scale)", "tolerance 1e-05", "flips: 0"]:
        assert f">{text}" in picture or f"{text} (" in picture, text
    assert picture.count("<polyline") == 5
    bpy.ops.wm.open_mainfile(filepath=str(out))  # the keys in the saved file give the reported residuals
    np.testing.assert_allclose(effector_errors(range(1, FRAMES + 1)), residuals, atol=2e-6)


@pytest.mark.parametrize("args, text", [
    ((), "the following arguments are required: --armature"),
    (("--armature", "Body", "--frames", "9-3"), "argument --frames: '9-3': the end frame comes before the start"),
    (("--armature", "Body", "--step", "0"), "argument --step: must be >= 1"),
])
def test_bad_arguments_exit_two_and_name_the_argument(scene, args, text, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(list(args))
    assert exit_.value.code == 2 and text in capsys.readouterr().err


def test_a_plot_that_is_not_svg_is_refused_by_name(scene, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--armature", "Body", "--frames", "1-5", "--plot", str(tmp_path / "report.png")])
    assert exit_.value.code == 2 and "argument --plot: the plot is SVG" in capsys.readouterr().err
    assert not (tmp_path / "report.png").exists()


def test_missing_armature_exits_one_with_one_line(scene, capsys):
    assert cli.main(["--armature", "Nobody"]) == 1
    err = capsys.readouterr().err
    assert "pinvik: error: No object named 'Nobody'" in err and err.count("\n") == 1


@pytest.mark.parametrize("flags", [("--report", "{scene}"), ("--plot", "{scene}"), ("--output", "{scene}"),
                                   ("--report", "{out}", "--plot", "{out}")])
def test_an_output_that_is_an_input_or_another_output_is_refused(scene, tmp_path, flags, capsys):
    before = scene.read_bytes()
    args = [f.format(scene=scene, out=tmp_path / "same.out") for f in flags]
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--armature", "Body", "--frames", "1-5", *args])
    assert exit_.value.code == 2 and "is the same file as the" in capsys.readouterr().err
    assert scene.read_bytes() == before and not (tmp_path / "same.out").exists()


def test_a_report_replaces_an_old_one_whole(scene, tmp_path):
    report = tmp_path / "report.json"
    report.write_text("old")
    assert cli.main(["--armature", "Body", "--frames", "1-5", "--report", str(report)]) == 0
    assert json.loads(report.read_text())["summary"]["frames"] == 5
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".pinvik-")] == []  # no temporary left
