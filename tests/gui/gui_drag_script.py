"""Runs inside a real Blender window (under Xvfb): drags a bone of the Rigify human metarig with the PinvIK
Drag tool, pressing, moving and releasing the mouse with Window.event_simulate, and photographs it.

    xvfb-run -a -s "-screen 0 1600x900x24" tools/blender.sh --factory-startup --enable-event-simulate \\
        --python-exit-code 1 --python tests/gui/gui_drag_script.py -- [--out DIR]

Both feet and the right hand are pinned. The script picks the PinvIK Drag tool, looks at the metarig from the
front, presses on the middle of the left forearm (the press selects it, as a click does), moves the mouse
up and out in steps and releases. Screenshots in DIR (default build/artefacts/gui):

    drag_before.png   the pinned metarig (an orange ring at each pin)
    drag_during.png   the mouse still down, the arm and the body following it (drag_viewport.png: its 3D viewport)
    drag_after.png    after the release

plus drag_result.json with the checks: the wrist followed the cursor (its screen position at the release is
where the cursor put it, within 2 px), the pins held in world space (1e-5), orange pin rings drawn around each
pin, Ctrl+Z gives back the pose from before the drag, a second drag cancelled with Esc leaves every channel
as it was, bit for bit, a third with five wheel notches down turns only the forearm and the upper arm,
one with Ctrl held moves the elbow (the forearm's head) and leaves the forearm's own rotation, Shift+Alt+G
drags the active bone until a click, and Shift+Alt+P pins the selected bone and unpins it again. Timers and os._exit as in gui_panel_script.py.
"""
import os
import sys

import addon_utils
import bpy
import numpy as np
from bpy_extras import view3d_utils

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import gui_harness  # noqa: E402

TIMEOUT = 90.0
PINS = ("foot.L", "foot.R", "hand.R")
BONE = "forearm.L"
MOVE = (-30, 60)  # px the mouse travels: up and in, where the arm reaches with the pins held
STEPS = 10


RUN = gui_harness.Run("gui_drag_script", lambda o: "drag_result.json", TIMEOUT)
OUT, RESULT, check, screenshot = RUN.out, RUN.result, RUN.check, RUN.screenshot


def _view3d(win):
    return gui_harness.view3d(win)[:2]


def channels_of(pb):
    return (pb.rotation_mode, tuple(pb.rotation_quaternion), tuple(pb.rotation_euler),
            tuple(pb.rotation_axis_angle), tuple(pb.location), tuple(pb.scale))


def channels(obj):
    return [channels_of(pb) for pb in obj.pose.bones]


def world(obj, bone, point="tail"):
    return np.array(obj.matrix_world @ getattr(obj.pose.bones[bone], point), dtype=np.float64)


def on_screen(region, point):
    """Window pixel coordinates (event_simulate's) of a world point."""
    p = view3d_utils.location_3d_to_region_2d(region, region.data, point)
    return np.array([region.x + p[0], region.y + p[1]])


def send(win, kind, value, at, **modifiers):
    """One event at window pixel `at`."""
    win.event_simulate(kind, value, x=int(at[0]), y=int(at[1]), **modifiers)


def press_at(win, at, **modifiers):
    """The mouse moved to `at`, then the left button pressed there (steps: yields seconds to wait)."""
    send(win, 'MOUSEMOVE', 'NOTHING', at)
    yield 0.1
    send(win, 'LEFTMOUSE', 'PRESS', at, **modifiers)
    yield 0.2


def move_by(win, start, offset, steps=5, **modifiers):
    """The mouse moved from `start` by `offset` px in `steps` moves; returns where it ends."""
    end = start
    for k in range(1, steps + 1):
        end = start + np.array(offset) * k / steps
        send(win, 'MOUSEMOVE', 'NOTHING', end, **modifiers)
        yield 0.05
    return end


def orange_near(path, centers, radius=14):
    """Orange pixels (the pin rings' colour) within `radius` px of each window point, from a screenshot."""
    img = bpy.data.images.load(path, check_existing=False)
    try:
        w, h = img.size
        px = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(px)
        rgb = px.reshape(h, w, 4)[:, :, :3]  # row 0 at the bottom, as window coordinates
    finally:
        bpy.data.images.remove(img)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    orange = (r > 0.8) & (g > 0.25) & (g < 0.65) & (b < 0.3)
    out = []
    for x, y in centers:
        x, y = int(round(x)), int(round(y))
        out.append(int(orange[max(0, y - radius):y + radius, max(0, x - radius):x + radius].sum()))
    return out


def build(win, area, region):
    addon_utils.enable("rigify", default_set=True)
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.object.armature_human_metarig_add()
        obj = bpy.context.object
        bpy.ops.object.mode_set(mode='POSE')
        bpy.ops.view3d.view_axis(type='FRONT')
        bpy.ops.view3d.view_all(center=False)
        bpy.ops.wm.tool_set_by_id(name="pinvik.drag_tool")
    import pinvik
    for name in PINS:
        pinvik.api.pin(obj, name)
    return obj


def steps():
    win = bpy.context.window_manager.windows[0]
    area, region = _view3d(win)
    area.spaces.active.overlay.show_overlays = True
    obj = build(win, area, region)
    name = obj.name
    yield 0.3
    tool = win.workspace.tools.from_space_view3d_mode('POSE', create=False)
    check("drag_tool_active", tool is not None and tool.idname == "pinvik.drag_tool",
          tool.idname if tool else None)
    before = channels(obj)
    pins_before = [world(obj, n) for n in PINS]
    wrist = world(obj, BONE)
    press = on_screen(region, (world(obj, BONE, "head") + wrist) / 2)
    shots = {"before": screenshot(win, area, region, "drag_before.png")}
    rings = orange_near(shots["before"], [on_screen(region, p) for p in pins_before])
    check("pins_drawn", min(rings) >= 20, dict(zip(PINS, rings)))

    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.ed.undo_push(message="before PinvIK drag")
    # Press, move in steps, look, release.
    yield from press_at(win, press)
    end = yield from move_by(win, press, MOVE, STEPS)
    yield 0.3
    shots["during"] = screenshot(win, area, region, "drag_during.png")
    path = os.path.join(OUT, "drag_viewport.png")  # the 3D viewport alone, as the README shows it
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.screen.screenshot_area(filepath=path, check_existing=False)
    check("forearm_selected_by_the_press", bpy.context.active_pose_bone is not None
          and bpy.context.active_pose_bone.name == BONE,
          getattr(bpy.context.active_pose_bone, "name", None))
    send(win, 'LEFTMOUSE', 'RELEASE', end)
    yield 0.5
    shots["after"] = screenshot(win, area, region, "drag_after.png")
    obj = bpy.data.objects[name]
    bpy.context.view_layer.update()
    # The grabbed point keeps its offset from the cursor: the wrist moved as far as the mouse did.
    wrist_after = on_screen(region, world(obj, BONE))
    target = on_screen(region, wrist) + (end - press)
    check("wrist_follows_the_cursor", np.abs(wrist_after - target).max() <= 2.0,
          {"wrist_px": wrist_after.round(2).tolist(), "cursor_target_px": target.round(2).tolist()})
    drift = [float(np.linalg.norm(world(obj, n) - p)) for n, p in zip(PINS, pins_before)]
    check("pins_hold", max(drift) <= 1e-5, dict(zip(PINS, drift)))
    check("pose_changed", channels(obj) != before, "the drag wrote the pose")
    turns = sorted(((pb.rotation_quaternion.angle, pb.name) for pb in obj.pose.bones), reverse=True)
    RESULT["largest_turns"] = [(name, round(angle, 4)) for angle, name in turns[:8]]
    RESULT["screenshots"] = shots

    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.ed.undo()
    yield 0.3
    obj = bpy.data.objects[name]
    check("undo_gives_the_pose_back", channels(obj) == before, "Ctrl+Z after the drag")

    # A drag cancelled with Esc: nothing changes, bit for bit.
    yield from press_at(win, press)
    p = yield from move_by(win, press, (-60, 40))
    moved = channels(bpy.data.objects[name]) != before
    send(win, 'ESC', 'PRESS', p)
    send(win, 'ESC', 'RELEASE', p)
    yield 0.3
    send(win, 'LEFTMOUSE', 'RELEASE', p)
    yield 0.3
    check("esc_restores_bit_for_bit", moved and channels(bpy.data.objects[name]) == before,
          f"moved while dragging: {moved}")

    # The wheel shortens the chain as Auto IK's does (up: shorter): five notches up from 7 bones leaves 2, so only
    # the forearm and the upper arm turn.
    yield from press_at(win, press)
    for _ in range(5):
        send(win, 'WHEELUPMOUSE', 'PRESS', press)
        yield 0.05
    p = yield from move_by(win, press, (-20, 30))
    send(win, 'LEFTMOUSE', 'RELEASE', p)
    yield 0.4
    obj = bpy.data.objects[name]
    turned = sorted(pb.name for pb, old in zip(obj.pose.bones, before) if channels_of(pb) != old)
    check("wheel_shortens_the_chain", turned == ["forearm.L", "upper_arm.L"], turned)

    # Ctrl at the press drags the head: the elbow follows the cursor, the forearm itself does not turn.
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.ed.undo_push(message="before the head drag")
    obj = bpy.data.objects[name]
    forearm_before = channels_of(obj.pose.bones[BONE])
    elbow = on_screen(region, world(obj, BONE, "head"))
    press = on_screen(region, (world(obj, BONE, "head") + world(obj, BONE)) / 2)  # where the forearm is now
    yield from press_at(win, press, ctrl=True)
    p = yield from move_by(win, press, (-10, 20), ctrl=True)
    send(win, 'LEFTMOUSE', 'RELEASE', p, ctrl=True)
    yield 0.4
    obj = bpy.data.objects[name]
    elbow_after = on_screen(region, world(obj, BONE, "head"))
    check("ctrl_drags_the_head", channels_of(obj.pose.bones[BONE]) == forearm_before
          and np.abs(elbow_after - (elbow + (p - press))).max() <= 2.0,
          {"elbow_px": elbow_after.round(2).tolist(), "target_px": (elbow + (p - press)).round(2).tolist()})

    # Shift+Alt+G drags the active bone (the forearm) without a press on it; a click confirms.
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.ed.undo_push(message="before the shortcut drag")
    keyed_before = channels(bpy.data.objects[name])
    at = on_screen(region, world(bpy.data.objects[name], BONE))
    send(win, 'MOUSEMOVE', 'NOTHING', at)
    yield 0.1
    send(win, 'G', 'PRESS', at, shift=True, alt=True)
    send(win, 'G', 'RELEASE', at, shift=True, alt=True)
    yield 0.2
    p = yield from move_by(win, at, (-15, 25))
    send(win, 'LEFTMOUSE', 'PRESS', p)
    send(win, 'LEFTMOUSE', 'RELEASE', p)
    yield 0.4
    obj = bpy.data.objects[name]
    wrist_px = on_screen(region, world(obj, BONE))
    check("shortcut_drag_follows_and_confirms", channels(obj) != keyed_before
          and np.abs(wrist_px - (at + (p - at))).max() <= 2.0,
          {"wrist_px": wrist_px.round(2).tolist(), "cursor_px": p.round(2).tolist()})

    # Shift+Alt+P pins the selected bone (the forearm, selected by the press), and again unpins it.
    over = on_screen(region, world(obj, "spine.003"))
    states = []
    for _ in range(2):
        send(win, 'MOUSEMOVE', 'NOTHING', over)
        send(win, 'P', 'PRESS', over, shift=True, alt=True)
        send(win, 'P', 'RELEASE', over, shift=True, alt=True)
        yield 0.3
        states.append(bpy.data.objects[name].pose.bones[BONE].pinvik_pin.pinned)
    check("shortcut_pins_and_unpins", states == [True, False], states)


RUN.start(steps)
