"""The PinvIK Drag tool in a real Blender 3.4 window under Xvfb: a press, a drag and a release sent with
Window.event_simulate (tests/gui/gui_drag_script.py does them and writes build/artefacts/gui/drag_*.png and
drag_result.json); here we assert that JSON and that the screenshots show the arm where it was dragged."""
import os

import numpy as np

from test_panel_gui import BLENDER_ARGS, OUT, ROOT, SCREEN, pytestmark, read_png, run_blender  # noqa: F401

SCRIPT = ROOT / "tests" / "gui" / "gui_drag_script.py"


def test_press_drag_and_release_pose_the_arm_with_the_pins_held():
    args = [a if not a.endswith("gui_panel_script.py") else str(SCRIPT) for a in BLENDER_ARGS]
    code, log, result, seconds = run_blender("drag", [str(ROOT / "tools" / "blender.sh"), *args, "--out", str(OUT)],
                                             dict(os.environ))
    failed = {k: v for k, v in result["checks"].items() if not v["ok"]}
    assert not result["errors"], "\n".join(result["errors"])
    assert not failed and result["ok"] and code == 0, failed
    assert "Traceback" not in log, log[-3000:]
    assert {"drag_tool_active", "pins_drawn", "wrist_follows_the_cursor", "pins_hold", "undo_gives_the_pose_back",
            "esc_restores_bit_for_bit", "wheel_shortens_the_chain", "ctrl_drags_the_head", "shortcut_drag_follows_and_confirms",
            "shortcut_pins_and_unpins"} <= set(result["checks"])
    shots = {k: read_png(v)[..., :3].astype(np.int16) for k, v in result["screenshots"].items()}
    for img in shots.values():
        assert img.shape[:2] == (SCREEN[1], SCREEN[0])
    changed = (np.abs(shots["after"] - shots["before"]).max(axis=2) > 25).mean()
    assert changed > 0.002, f"the viewport hardly changed ({changed:.4f} of the window)"
    print(f"drag: {seconds:.1f} s, {changed:.4f} of the window changed")
