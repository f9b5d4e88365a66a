"""The PinvIK sidebar tab in a real Blender 3.4 window under Xvfb (`.venv/bin/python -m pytest tests/gui`).

Each test starts Blender once with tests/gui/gui_panel_script.py, which builds the scene, switches the sidebar
to the PinvIK tab, writes screenshots and a JSON result to build/artefacts/gui/ (kept for CI: {mode}_panel.png,
{mode}_panel_again.png, {mode}_other_tab.png, {mode}_result.json, {mode}.log) and quits with os._exit.
Here we assert on that JSON, and decode the PNGs again with numpy to check that the sidebar region really
differs between the PinvIK tab and another tab.

Thresholds (fraction of the sidebar region's pixels, 229 x 732 at factory settings on a 1600x900 screen, whose
largest channel differs by more than 0.1 between two shots):
  - two shots of the same state: measured 0.0 exactly (Mesa renders deterministically, the cursor is not
    captured); allowed NOISE_MAX = 0.001.
  - PinvIK tab with the native solver vs the Animation tab: measured 0.19. Required FULL_PANEL_MIN = 0.10: half
    the measured value, and twice what the error box gives (0.05, the nocore case), so a panel that draws only
    its header (0.023, tried with a draw() that returns early) or its error box fails.
  - the "Native solver missing" box vs the Animation tab: measured 0.05; required ERROR_BOX_MIN = 0.02 (a
    header-only panel passes this, but not the red-pixel check below).
Text-like pixels (luma > 0.75, left of the tab strip) grouped into lines: the full panel has 19 lines of white
text (the Animation tab 4, the error-box panel 1: its header, its box text is red); required FULL_PANEL_LINES
= 12. Red alert pixels (the error box): 2443 measured with the box, 0 without; required ERROR_BOX_RED = 1000.
"""
import json
import os
import pathlib
import shutil
import signal
import struct
import subprocess
import time
import zlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "tests" / "gui" / "gui_panel_script.py"
OUT = ROOT / "build" / "artefacts" / "gui"
TIMEOUT = 120  # seconds per Blender run; a run takes about 9 s here
SCREEN = (1600, 900)
XVFB = ["xvfb-run", "-a", "-s", f"-screen 0 {SCREEN[0]}x{SCREEN[1]}x24"]
# --enable-event-simulate: Blender 3.4 has no API to pick a sidebar tab, so the script sends Ctrl+wheel events.
# --python-exit-code 1: quit at once if the script fails before its timer runs (it quits itself otherwise).
BLENDER_ARGS = ["--factory-startup", "--enable-event-simulate", "--python-exit-code", "1", "--python", str(SCRIPT),
                "--"]

CHANGED = 0.1
NOISE_MAX = 0.001
FULL_PANEL_MIN = 0.10
ERROR_BOX_MIN = 0.02
FULL_PANEL_LINES = 12
ERROR_BOX_RED = 1000

pytestmark = pytest.mark.skipif(not (shutil.which("xvfb-run") and shutil.which("blender")),
                                reason="needs xvfb-run and Blender (apt-get install xvfb blender)")


def read_png(path):
    """(h, w, channels) uint8, row 0 at the top: 8-bit RGB/RGBA, non-interlaced (what Blender writes)."""
    data = pathlib.Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    pos, idat = 8, []
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
    assert depth == 8 and ctype in (2, 6) and interlace == 0, f"{path}: unsupported PNG layout"
    bpp = 3 if ctype == 2 else 4
    raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8).reshape(h, w * bpp + 1)
    out = np.empty((h, w * bpp), np.uint8)
    prev = np.zeros(w * bpp, np.uint8)
    for r in range(h):
        kind, line = raw[r, 0], raw[r, 1:]
        if kind == 0:
            cur = line.copy()
        elif kind == 1:  # Sub: a running sum per channel
            cur = np.cumsum(line.reshape(w, bpp), axis=0, dtype=np.int64).astype(np.uint8).ravel()
        elif kind == 2:  # Up
            cur = line + prev
        else:  # Average (3), Paeth (4): sequential along the row, in plain Python (~0.5 s per screenshot)
            x, up, cur = line.tolist(), prev.tolist(), [0] * (w * bpp)
            if kind == 3:
                for i in range(bpp):
                    cur[i] = (x[i] + (up[i] >> 1)) & 255
                for i in range(bpp, w * bpp):
                    cur[i] = (x[i] + ((cur[i - bpp] + up[i]) >> 1)) & 255
            else:
                for i in range(bpp):
                    cur[i] = (x[i] + up[i]) & 255
                for i in range(bpp, w * bpp):
                    a, b, c = cur[i - bpp], up[i], up[i - bpp]
                    pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - c - c)  # |p-a|, |p-b|, |p-c|, p = a+b-c
                    cur[i] = (x[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
            cur = np.array(cur, np.uint8)
        out[r], prev = cur, cur
    return out.reshape(h, w, bpp)


def run_blender(mode, command, env):
    """Runs one Blender session; returns (exit code, log, result JSON, seconds)."""
    OUT.mkdir(parents=True, exist_ok=True)
    for old in OUT.glob(f"{mode}_*"):
        old.unlink()
    log_path = OUT / f"{mode}.log"
    start = time.monotonic()
    # Own session so a hung run can be killed with its Xvfb (xvfb-run starts it in our process group).
    with subprocess.Popen(XVFB + command, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, start_new_session=True) as proc:
        try:
            log, _ = proc.communicate(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            log, _ = proc.communicate()
            log_path.write_text(log)
            pytest.fail(f"Blender ({mode}) did not finish within {TIMEOUT} s; log in {log_path}:\n{log[-3000:]}")
    seconds = time.monotonic() - start
    log_path.write_text(log)
    result_path = OUT / f"{mode}_result.json"
    assert result_path.exists(), f"no {result_path} (exit code {proc.returncode}); log:\n{log[-3000:]}"
    return proc.returncode, log, json.loads(result_path.read_text()), seconds


def check_run(mode, code, log, result):
    failed = {k: v for k, v in result["checks"].items() if not v["ok"]}
    assert not result["errors"], "\n".join(result["errors"])
    assert not failed, f"failed checks: {json.dumps(failed, indent=1)}"
    assert result["ok"] and code == 0, f"exit code {code}, ok {result['ok']}"
    assert "Traceback" not in log, f"a Python traceback in the {mode} log:\n{log[-3000:]}"
    assert result["window"] == list(SCREEN)


def sidebar_change(result):
    """Fraction of sidebar pixels that differ between the PinvIK tab and the other tab, from the PNGs."""
    shots = result["screenshots"]
    box = result["sidebar_region_png"]
    crops = {}
    for key in ("panel", "other_tab"):
        path = pathlib.Path(shots[key])
        assert path.is_file() and path.parent == OUT, f"missing screenshot {path}"
        img = read_png(path)
        assert img.shape[:2] == (SCREEN[1], SCREEN[0]), f"{path}: {img.shape}"
        crops[key] = img[box["top"]:box["bottom"], box["left"]:box["right"], :3].astype(np.int16)
    assert crops["panel"].shape[:2] == (result["sidebar_region"]["height"], result["sidebar_region"]["width"])
    diff = np.abs(crops["panel"] - crops["other_tab"]).max(axis=2) / 255.0
    return float((diff > CHANGED).mean())


def test_panel_with_native_solver():
    code, log, result, seconds = run_blender(
        "native", [str(ROOT / "tools" / "blender.sh"), *BLENDER_ARGS, "--mode", "native", "--out", str(OUT)],
        dict(os.environ))
    check_run("native", code, log, result)
    assert 0 <= result["residual"] < 1e-4
    px = result["pixels"]
    assert px["panel_vs_panel_again"]["changed_fraction"] <= NOISE_MAX, px["panel_vs_panel_again"]
    changed = sidebar_change(result)
    assert changed == pytest.approx(px["panel_vs_other_tab"]["changed_fraction"], abs=0.002), \
        "Blender's and numpy's reading of the screenshots disagree"
    assert changed >= FULL_PANEL_MIN, f"the sidebar changed in only {changed:.3f} of its pixels"
    assert px["panel"]["text_lines"] >= FULL_PANEL_LINES, px["panel"]
    assert px["panel"]["red_pixels"] < ERROR_BOX_RED / 10, "an alert (red) box is drawn in the panel"
    print(f"native: {seconds:.1f} s, sidebar changed {changed:.3f}, {px['panel']['text_lines']} text lines")


def test_panel_without_native_solver():
    """pinvik_core not importable: the add-on still registers and the panel shows its error box, no traceback."""
    layout = ROOT / "build" / "blender"
    # Lays out build/blender/scripts/addons/pinvik first; fails afterwards when pinvik_core is not built,
    # which this test does not need.
    subprocess.run([str(ROOT / "tools" / "blender_path.sh")], cwd=ROOT, capture_output=True, check=False)
    assert (layout / "scripts" / "addons" / "pinvik" / "__init__.py").is_file()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(BLENDER_USER_SCRIPTS=str(layout / "scripts"), PYTHONNOUSERSITE="1")
    code, log, result, seconds = run_blender(
        "nocore", ["blender", "--addons", "pinvik", *BLENDER_ARGS, "--mode", "nocore", "--out", str(OUT)], env)
    check_run("nocore", code, log, result)
    assert result["checks"]["addon_registered"]["ok"] and result["checks"]["native_missing"]["ok"]
    assert result["native_status"] == "pinvik_core missing"
    px = result["pixels"]
    assert px["panel_vs_panel_again"]["changed_fraction"] <= NOISE_MAX, px["panel_vs_panel_again"]
    changed = sidebar_change(result)
    assert changed == pytest.approx(px["panel_vs_other_tab"]["changed_fraction"], abs=0.002)
    assert changed >= ERROR_BOX_MIN, f"the sidebar changed in only {changed:.3f} of its pixels"
    assert px["panel"]["red_pixels"] >= ERROR_BOX_RED, f"no red error box: {px['panel']}"
    assert px["panel"]["text_lines"] < FULL_PANEL_LINES, "the full panel is drawn without the native solver"
    print(f"nocore: {seconds:.1f} s, sidebar changed {changed:.3f}, {px['panel']['red_pixels']} red pixels")
