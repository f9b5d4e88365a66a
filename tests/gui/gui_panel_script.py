"""Runs inside a real Blender window (under Xvfb) and photographs the PinvIK sidebar tab.

    xvfb-run -a -s "-screen 0 1600x900x24" tools/blender.sh --factory-startup --enable-event-simulate \\
        --python-exit-code 1 --python tests/gui/gui_panel_script.py -- [--mode native|nocore] [--out DIR]

(DIR defaults to build/artefacts/gui; tests/gui/test_panel_gui.py runs this, once per mode.)

Builds a three-bone armature in Pose Mode with one PinvIK target (effector "Lower", goal the empty "Goal"),
solves it with bpy.ops.pinvik.solve() so the residual shows, opens the 3D viewport's sidebar on the "PinvIK"
tab and writes three screenshots of the window to --out:

    {mode}_panel.png        the PinvIK tab
    {mode}_panel_again.png  the same state again (the noise floor of the comparison: should be 0)
    {mode}_other_tab.png    the same window with the sidebar on another tab

plus {mode}_result.json: the checks below, the sidebar region's bounds and pixel statistics of the three shots
cropped to it. --mode nocore expects pinvik_core not to be importable (the panel's "Native solver missing" box).

Choosing the tab: Blender 3.4 has no Python API for a region's active panel category (`Region.active_panel_category`
arrived in 4.1; here Region has only type/x/y/width/height/view2d/alignment/data), and the factory sidebar opens on
"Item". So on 3.4 the script does what a user does: Ctrl+wheel over the sidebar's tab strip, sent with
Window.event_simulate (needs --enable-event-simulate), one step at a time until PinvIK_PT_main.draw runs. On 4.1+
it sets region.active_panel_category instead.

Blender keeps running after this file returns, and an exception inside a bpy.app.timers callback does not make
--python-exit-code fail, so every step runs in a timer that catches everything, writes the JSON and leaves with
os._exit(0 if all checks passed else 1); the pytest side asserts the JSON, not just the exit code.
(--python-exit-code 1 still matters: it makes Blender quit at once if this file fails before the timer starts.)
"""
import os
import sys
import time
import traceback

import bpy
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import gui_harness  # noqa: E402

TIMEOUT = 90.0          # seconds of wall time for the whole script (the pytest side allows 120)
WHITE = 0.75            # luma above which a pixel counts as text (default theme text ~0.9, widgets <= 0.45)
TAB_STRIP = 24          # px at UI scale 1: the sidebar's tab strip (its right edge), left out of the text count
CHANGED = 0.1           # a pixel differs between shots when some channel differs by more than this (~26/255)

RUN = gui_harness.Run("gui_panel_script", lambda o: f"{o['mode']}_result.json", TIMEOUT, {"mode": "native"})
MODE, OUT, RESULT, check = RUN.options["mode"], RUN.out, RUN.result, RUN.check
RESULT["mode"] = MODE
STATE = {"panel_draws": 0, "panel_draw_errors": [], "ui_redraws": 0, "posing_draws": 0}


# --- instrumentation: is the panel drawn, did its draw raise, has the sidebar been redrawn -----------------

def _instrument():
    import pinvik.panel
    cls = pinvik.panel.PINVIK_PT_main
    original = cls.draw

    def draw(self, context):
        STATE["panel_draws"] += 1
        try:
            return original(self, context)
        except Exception:
            STATE["panel_draw_errors"].append(traceback.format_exc())
            raise

    cls.draw = draw  # Blender looks the method up on the class at every draw
    posing = getattr(pinvik.panel, "PINVIK_PT_posing", None)  # the sub-panel, laid out with the panel
    if posing is not None:
        drawn = posing.draw

        def draw_posing(self, context):
            STATE["posing_draws"] += 1
            try:
                return drawn(self, context)
            except Exception:
                STATE["panel_draw_errors"].append(traceback.format_exc())
                raise

        posing.draw = draw_posing

    def count_ui_redraw():
        STATE["ui_redraws"] += 1

    STATE["handle"] = bpy.types.SpaceView3D.draw_handler_add(count_ui_redraw, (), 'UI', 'POST_PIXEL')


# --- the scene ---------------------------------------------------------------------------------------------

_view3d = gui_harness.view3d


def build_scene(win, area, region):
    scene = bpy.context.scene
    for name in ("Cube",):
        if name in bpy.data.objects:
            bpy.data.objects.remove(bpy.data.objects[name])
    data = bpy.data.armatures.new("Rig")
    obj = bpy.data.objects.new("Rig", data)
    scene.collection.objects.link(obj)
    goal = bpy.data.objects.new("Goal", None)
    goal.empty_display_type = 'SPHERE'
    goal.empty_display_size = 0.15
    goal.location = (1.0, 0.0, 2.2)
    scene.collection.objects.link(goal)
    for o in scene.objects:  # (after the removal above, view_layer.objects may still yield None)
        o.select_set(False)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.object.mode_set(mode='EDIT')
        parent = None
        for i, name in enumerate(("Root", "Upper", "Lower")):
            eb = data.edit_bones.new(name)
            eb.head, eb.tail = (0, 0, i), (0, 0, i + 1)
            eb.parent, eb.use_connect = parent, parent is not None
            parent = eb
        bpy.ops.object.mode_set(mode='POSE')
    from pinvik import compat
    for b in data.bones:
        compat.select_bone(obj, b.name, b.name == "Lower")
    data.bones.active = data.bones["Lower"]
    t = obj.pinvik.targets.add()
    t.bone, t.goal, t.chain_count = "Lower", goal, 2
    obj.pinvik.active_index = 0
    return obj, t


# --- pixels ------------------------------------------------------------------------------------------------

def load_rgb(path):
    """(h, w, 3) float32, row 0 at the bottom (Blender's image and window convention)."""
    img = bpy.data.images.load(path, check_existing=False)
    try:
        w, h = img.size
        px = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(px)
        return px.reshape(h, w, 4)[:, :, :3].copy()
    finally:
        bpy.data.images.remove(img)


def text_lines(crop):
    """Text-like pixels of a sidebar crop (row 0 at the top) left of the tab strip, and the lines they make:
    runs of rows with text pixels, merged across gaps of up to 4 rows (a line of glyphs is ~10 px tall and lines
    of widgets are ~29 px apart at UI scale 1)."""
    strip = round(TAB_STRIP * bpy.context.preferences.system.ui_scale)
    luma = crop[:, :-strip] @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    rows = np.flatnonzero((luma > WHITE).sum(axis=1) >= 2)
    starts = rows[np.r_[True, np.diff(rows) > 4]] if len(rows) else rows
    return {"text_pixels": int((luma > WHITE).sum()), "text_lines": int(len(starts)),
            "text_line_tops": [int(v) for v in starts]}


def red_pixels(crop):
    r, g, b = crop[..., 0], crop[..., 1], crop[..., 2]
    return int(np.count_nonzero((r > 0.55) & (r > 1.6 * g) & (r > 1.6 * b)))


def compare(shots, bounds):
    x, y, w, h = bounds["x"], bounds["y"], bounds["width"], bounds["height"]
    crops = {}
    for key, path in shots.items():
        rgb = load_rgb(path)
        RESULT.setdefault("image_size", [rgb.shape[1], rgb.shape[0]])
        crops[key] = rgb[y:y + h, x:x + w][::-1]  # flipped to PNG order: row 0 at the top
    stats = {}
    for key, crop in crops.items():
        stats[key] = {"mean_rgb": [round(float(v), 4) for v in crop.reshape(-1, 3).mean(axis=0)],
                      "red_pixels": red_pixels(crop), **text_lines(crop)}

    def diff(a, b):
        d = np.abs(crops[a] - crops[b]).max(axis=2)
        return {"changed_fraction": round(float((d > CHANGED).mean()), 5),
                "mean_abs_diff": round(float(d.mean()), 5)}

    stats["panel_vs_other_tab"] = diff("panel", "other_tab")
    stats["panel_vs_panel_again"] = diff("panel", "panel_again")
    return stats


# --- the steps (a generator the timer advances; each yield is the seconds to wait) ---------------------------

def redraws(region, count=1, limit=10.0):
    """Until the sidebar has been drawn `count` more times."""
    start, t = STATE["ui_redraws"], time.monotonic()
    while STATE["ui_redraws"] < start + count:
        if time.monotonic() - t > limit:
            raise RuntimeError(f"the sidebar was not redrawn within {limit} s")
        region.tag_redraw()  # one tag gives one redraw
        yield 0.05


def settle(region, drawn, streak=2, most=12):
    """Until `streak` sidebar redraws in a row did (drawn=True) or did not call PINVIK_PT_main.draw; False when
    that takes more than `most` redraws. (A tab switch shows up one or two redraws after its event.)"""
    run = 0
    for _ in range(most):
        before = STATE["panel_draws"]
        yield from redraws(region)
        run = run + 1 if (STATE["panel_draws"] > before) == drawn else 0
        if run >= streak:
            return True
    return False


screenshot = RUN.screenshot


def select_tab(win, ui, step):
    """One step through the sidebar's tabs (+1 next, -1 previous)."""
    if hasattr(ui, "active_panel_category"):  # Blender 4.1+: forward means PinvIK, back means Item
        ui.active_panel_category = "PinvIK" if step > 0 else "Item"
        return
    # The tab strip is the rightmost ~20 px of a right-aligned sidebar: the wheel turns tabs there.
    x, y = ui.x + ui.width - 8, ui.y + ui.height - 40
    win.event_simulate('MOUSEMOVE', 'NOTHING', x=x, y=y)
    win.event_simulate('WHEELDOWNMOUSE' if step > 0 else 'WHEELUPMOUSE', 'PRESS', ctrl=True, x=x, y=y)


def steps():
    win = bpy.context.window_manager.windows[0]
    area, region, ui = _view3d(win)
    RESULT["window"] = [win.width, win.height]
    _instrument()
    from pinvik import native
    RESULT["native_status"] = native.STATUS
    check("addon_registered", hasattr(bpy.types, "PINVIK_PT_main") and hasattr(bpy.types.Object, "pinvik"),
          "bpy.types.PINVIK_PT_main and Object.pinvik exist")
    panel = getattr(bpy.types, "PINVIK_PT_main", None)
    check("panel_in_pinvik_tab", (getattr(panel, "bl_space_type", None), getattr(panel, "bl_region_type", None),
                                  getattr(panel, "bl_category", None)) == ('VIEW_3D', 'UI', "PinvIK"),
          "the panel is in the 3D viewport's sidebar, tab PinvIK")
    if MODE == "nocore":
        check("native_missing", native.core is None, native.ERROR)
    else:
        check("native_loaded", native.core is not None, native.STATUS if native.core else native.ERROR)

    obj, target = build_scene(win, area, region)
    rig_name = obj.name
    if native.core is not None:
        with bpy.context.temp_override(window=win, area=area, region=region):
            bpy.ops.ed.undo_push(message="before PinvIK solve")
        pose_before = pose_state(bpy.data.objects[rig_name])
        with bpy.context.temp_override(window=win, area=area, region=region):
            ret = bpy.ops.pinvik.solve('EXEC_DEFAULT', True)  # True: push an undo step, as the UI does
        check("solve_changed_pose", pose_state(bpy.data.objects[rig_name]) != pose_before, "the solve moved bones")
        check("solve_finished", ret == {'FINISHED'}, str(ret))
        check("residual_small", 0 <= target.residual < 1e-4, target.residual)
        RESULT["residual"] = target.residual
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.view3d.view_all(center=False)
    space = area.spaces.active
    space.show_region_ui = True
    yield from redraws(ui, 2)
    bounds = {"x": ui.x, "y": ui.y, "width": ui.width, "height": ui.height}  # window pixels, origin bottom-left
    RESULT["sidebar_region"] = bounds
    RESULT["sidebar_region_png"] = {"left": ui.x, "top": win.height - (ui.y + ui.height),
                                    "right": ui.x + ui.width, "bottom": win.height - ui.y}
    check("sidebar_open", ui.width > 100 and ui.height > 300, bounds)

    # Step through the tabs until the PinvIK panel draws: forward (the wheel stops at the last tab), then back.
    tabs = 0
    found = yield from settle(ui, True, most=3)  # (the factory file opens on "Item")
    for direction in () if found else (+1, -1):
        for _ in range(12):
            select_tab(win, ui, direction)
            tabs += direction
            found = yield from settle(ui, True, most=4)
            if found:
                break
        if found:
            break
    RESULT["tab_steps"] = tabs
    if not check("panel_drawn", found, f"PINVIK_PT_main.draw ran {STATE['panel_draws']} times, {tabs} tab steps"):
        return
    shots = {"panel": screenshot(win, area, region, f"{MODE}_panel.png")}
    check("panel_still_drawn", (yield from settle(ui, True)), "the PinvIK tab stays active")
    shots["panel_again"] = screenshot(win, area, region, f"{MODE}_panel_again.png")

    # Another tab: one step back towards "Item" (PinvIK registers last, so it is the last tab).
    select_tab(win, ui, -1 if tabs > 0 else +1)
    check("other_tab_hides_panel", (yield from settle(ui, False)),
          "PINVIK_PT_main.draw stops running once the sidebar shows another tab")
    shots["other_tab"] = screenshot(win, area, region, f"{MODE}_other_tab.png")
    RESULT["screenshots"] = shots
    check("panel_draw_no_exception", not STATE["panel_draw_errors"], STATE["panel_draw_errors"][:1])
    if MODE == "native":  # the "Drag and Pins" sub-panel is laid out (drawn) with the panel, scrolled or not
        check("posing_subpanel_drawn", STATE["posing_draws"] > 0, STATE["posing_draws"])
    RESULT["pixels"] = compare(shots, bounds)

    if native.core is not None:  # Ctrl+Z after Solve gives the pose back (undo needs this real window)
        with bpy.context.temp_override(window=win, area=area, region=region):
            bpy.ops.ed.undo()
        yield from redraws(ui, 1)
        check("undo_restores_pose", pose_state(bpy.data.objects[rig_name]) == pose_before,
              "the pose after ed.undo equals the pose before pinvik.solve")
        yield from modal_bake(win, area, region, ui, bpy.data.objects[rig_name])


def _action(obj):
    return obj.animation_data.action if obj.animation_data is not None else None


def modal_bake(win, area, region, ui, obj):
    """The Bake operator in a window: it runs modal with the percentage in the status bar, Esc cancels it
    with nothing written, and left alone it keys the range."""
    obj_name = obj.name
    goal = bpy.data.objects["Goal"]
    for frame, loc in ((1, (1.0, 0.0, 2.2)), (40, (-0.8, 0.6, 2.0))):
        goal.location = loc
        goal.keyframe_insert("location", frame=frame)
    # Under a still parent the goal is sampled by stepping through the frames (a goal moved only by
    # its own F-curves is read from them, with no frame to see and nothing hidden).
    still = bpy.data.objects.new("StillParent", None)
    bpy.context.scene.collection.objects.link(still)
    goal.parent = still
    with bpy.context.temp_override(window=win, area=area, region=region):
        ret = bpy.ops.pinvik.bake('EXEC_DEFAULT', frame_start=1, frame_end=200000)
    check("bake_runs_modal", ret == {'RUNNING_MODAL'}, str(ret))
    scene = bpy.context.scene
    frame_before = scene.frame_current
    sampling = False
    for _ in range(100):  # up to 10 s: the bake steps through frames between events while it samples
        yield 0.1
        sampling = scene.frame_current != frame_before
        if sampling:
            break
    # While sampling, the armature (its transform is fixed) is disabled in the viewport so Blender
    # does not evaluate it; the screenshot shows what the user sees then.
    hidden_while_sampling = obj.hide_viewport
    screenshot(win, area, region, f"{MODE}_bake_sampling.png")
    win.event_simulate(type='ESC', value='PRESS')
    win.event_simulate(type='ESC', value='RELEASE')
    for _ in range(100):  # up to 10 s for the modal operator to see the key on a loaded machine
        yield 0.1
        if scene.frame_current == frame_before:
            break
    frame_after_esc = scene.frame_current
    yield 0.5  # and it stays there: the bake stopped, it did not just pass frame 1
    check("esc_cancels_bake", sampling and frame_after_esc == frame_before == scene.frame_current
          and _action(obj) is None, f"sampling seen: {sampling}; after Esc the frame is back at {frame_before} "
          "and stays there, and the armature has no action: nothing was written")
    check("armature_hidden_while_sampling_and_back_after_esc", hidden_while_sampling and not obj.hide_viewport,
          f"hidden while sampling: {hidden_while_sampling}; hidden after Esc: {obj.hide_viewport}")
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.ed.undo_push(message="before PinvIK bake")
        ret = bpy.ops.pinvik.bake('EXEC_DEFAULT', True, frame_start=1, frame_end=40)
    for _ in range(200):  # up to 20 s
        if _action(obj) is not None:
            break
        yield 0.1
    action = _action(obj)
    check("modal_bake_writes_keys", action is not None, "the bake left an action")
    if action is not None:
        bpy.context.scene.frame_set(20)
        tail = obj.matrix_world @ obj.pose.bones["Lower"].tail
        err = (tail - goal.matrix_world.translation).length
        check("modal_bake_reaches_goal", err < 1e-4, err)
        with bpy.context.temp_override(window=win, area=area, region=region):
            bpy.ops.ed.undo()
        yield 0.2
        check("undo_removes_bake", _action(bpy.data.objects[obj_name]) is None, "ed.undo after the bake")


def pose_state(obj):
    return [tuple(round(v, 7) for v in (*pb.rotation_quaternion, *pb.rotation_euler, *pb.location, *pb.scale))
            for pb in obj.pose.bones]


RUN.start(steps)
