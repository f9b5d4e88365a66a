"""addon/report_plot.py without Blender: the bake's SVG says what it shows (names, axes, tolerance, flips)."""
import importlib.util
import pathlib
import xml.etree.ElementTree as ET

import numpy as np

_spec = importlib.util.spec_from_file_location(
    "report_plot", pathlib.Path(__file__).resolve().parents[2] / "addon" / "report_plot.py")
report_plot = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(report_plot)

NS = "{http://www.w3.org/2000/svg}"


def draw(residuals, names, flips=None, tolerance=1e-5):
    frames = np.arange(10, 10 + len(residuals))
    return ET.fromstring(report_plot.svg(frames, residuals, names, tolerance, flips))


def texts(root):
    return [t.text for t in root.iter(f"{NS}text")]


def test_legend_names_every_effector_with_its_worst_residual_and_axes_are_labelled():
    r = np.column_stack([np.full(50, 2e-6), np.geomspace(1e-3, 1e-8, 50)])
    root = draw(r, ["forearm.L", "ear <&> tip"])
    shown = texts(root)
    assert "forearm.L (2.0e-06)" in shown and "ear <&> tip (1.0e-03)" in shown  # escaped, read back whole
    assert "frame" in shown and "residual (armature units, log scale)" in shown
    assert "tolerance 1e-05" in shown and "flips: 0" in shown
    assert len(list(root.iter(f"{NS}polyline"))) == 2
    assert {"1e-8", "1e-5", "1e-3"} <= set(shown)  # a label per decade over the data's range
    assert "10" in shown or "20" in shown  # frame ticks start at the first frame's decade


def test_tolerance_line_lies_inside_the_plot_and_curves_follow_the_log_scale():
    r = np.column_stack([np.full(5, 1e-6), np.full(5, 1e-7)])
    root = draw(r, ["a", "b"])
    dashed = [l for l in root.iter(f"{NS}line") if l.get("stroke-dasharray")]
    assert len(dashed) == 1
    frame = next(e for e in root.iter(f"{NS}rect") if e.get("fill") == "none")
    top, bottom = float(frame.get("y")), float(frame.get("y")) + float(frame.get("height"))
    y_tol = float(dashed[0].get("y1"))
    assert top < y_tol < bottom
    ya, yb = [float(p.get("points").split()[0].split(",")[1]) for p in root.iter(f"{NS}polyline")]
    assert ya < yb <= bottom  # 1e-6 above 1e-7 (the lowest decade, on the bottom edge), and one decade apart as 1e-5 is from 1e-6
    assert abs((yb - ya) - (ya - y_tol)) < 0.2


def test_flips_are_marked_per_frame_and_listed_per_bone():
    r = np.full((30, 1), 1e-6)
    root = draw(r, ["hand"], flips={"forearm.L": [12.0, 20.0], "upper_arm.L": [25.0]})
    marks = [l for l in root.iter(f"{NS}line") if l.find(f"{NS}title") is not None]
    assert sorted(l.find(f"{NS}title").text for l in marks) == [
        "flip: forearm.L at frame 12", "flip: forearm.L at frame 20", "flip: upper_arm.L at frame 25"]
    shown = texts(root)
    assert "flips: 3" in shown and "forearm.L: 12, 20" in shown and "upper_arm.L: 25" in shown


def test_zero_and_non_finite_residuals_still_draw():
    r = np.array([[0.0], [np.inf], [np.nan], [1e-4]])
    root = draw(r, ["x"])
    points = next(root.iter(f"{NS}polyline")).get("points").split()
    assert len(points) == 4 and all(np.isfinite([float(v) for p in points for v in p.split(",")]))
