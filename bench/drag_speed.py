"""Live posing: what one mouse move of a PinvIK drag costs, and the updates per second it sustains.

    tools/bpy.sh 5.3 bench/drag_speed.py        (also under 4.5, 5.0; or tools/blender.sh -b --python ...)

A mouse move is DragSession.step with the operator's budget (drag_operator.MOVE_ITERATIONS per stage): the
solve from the pose the move before left, the pose bones that turned written, and (in the operator) a redraw request, which costs nothing measurable here. Blender then
evaluates the armature before it draws; that is its own work, not the drag's, and is shown beside it
("with evaluation": view_layer.update() after each step). Cases:

  metarig    the Rigify human metarig, both feet and the right hand pinned, the left hand dragged around a
             10 cm circle that bends in towards the chain's top (reachable with the pins held), 400 moves
  rigify fk  the generated Rigify rig, the left FK hand dragged around the same circle (its chain runs
             through the locked mechanism bone to the FK upper arm), the FK feet pinned, 400 moves

Each row: median and 95th percentile of a move in ms, moves per second at the median, and the largest
residual of the dragged bone and of the pins over the run, and what the press cost (DragSession: the rig read,
its checks, the chains). The target is 2 ms a move.
"""
import os
import sys
import time

import bpy
import addon_utils  # noqa: E402 (importable once bpy is, when bpy is a module)
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests", "blender"))
MOVES = 400


def _pinvik():
    import subprocess
    layout = subprocess.run([os.path.join(ROOT, "tools", "blender_path.sh")], capture_output=True, text=True,
                            check=True).stdout.strip()
    for p in (os.path.join(layout, "python"), os.path.join(layout, "scripts", "addons")):
        if p not in sys.path:
            sys.path.insert(0, p)
    import pinvik
    if not hasattr(bpy.types.Object, "pinvik"):
        pinvik.register()
    return pinvik


def _circle(start, inward, k, radius=0.1):
    """A point of a circle through `start` that bends inwards (towards `inward`), so a straight limb reaches it."""
    u = inward / np.linalg.norm(inward)
    v = np.cross(u, (0.0, 0.0, 1.0))
    v /= np.linalg.norm(v)
    a = 2 * np.pi * k / 100
    return start + radius * ((1 - np.cos(a)) * u + np.sin(a) * v)


def run(name, obj, bone, pins):
    pinvik = _pinvik()
    from pinvik.drag import DragSession
    from pinvik.drag_operator import MOVE_ITERATIONS
    for p in pins:
        pinvik.api.pin(obj, p)
    rows = []
    for evaluate in (False, True):
        t = time.perf_counter()
        session = DragSession(obj, bone)  # the press: the rig read, its checks and the chains
        press = 1e3 * (time.perf_counter() - t)
        start = np.array(session.grabbed)
        top = obj.pose.bones[session.chain[-1]]
        inward = np.array(obj.matrix_world @ top.head, dtype=np.float64) - start
        times, worst, worst_pin = [], 0.0, 0.0
        for k in range(1, MOVES + 1):
            point = _circle(start, inward, k)
            t = time.perf_counter()
            report = session.step(point, MOVE_ITERATIONS)
            if evaluate:
                bpy.context.view_layer.update()
            times.append(time.perf_counter() - t)
            worst = max(worst, report.residual)
            worst_pin = max([worst_pin] + list(report.pins.values()))
        session.cancel()
        ms = 1e3 * np.array(times)
        rows.append((f"{name}{' with evaluation' if evaluate else ''}", np.median(ms), np.percentile(ms, 95),
                     1e3 / np.median(ms), worst, worst_pin, len(session.chain), press))
    return rows


def main():
    addon_utils.enable("rigify", default_set=True)
    bpy.ops.object.armature_human_metarig_add()
    meta = bpy.context.object
    bpy.ops.object.mode_set(mode='POSE')
    rows = run("metarig", meta, "hand.L", ("foot.L", "foot.R", "hand.R"))
    bpy.ops.object.mode_set(mode='OBJECT')
    bpy.ops.pose.rigify_generate()
    rig = bpy.data.objects["rig"]
    bpy.data.objects.remove(meta)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode='POSE')
    rows += run("rigify fk", rig, "hand_fk.L", ("foot_fk.L", "foot_fk.R"))
    print(f"Blender {bpy.app.version_string}, {MOVES} moves per row")
    print(f"{'case':<28} {'median ms':>9} {'p95 ms':>7} {'moves/s':>8} {'residual':>9} {'pins':>9} {'chain':>5} "
          f"{'press ms':>8}")
    for r in rows:
        print(f"{r[0]:<28} {r[1]:9.3f} {r[2]:7.3f} {r[3]:8.0f} {r[4]:9.1e} {r[5]:9.1e} {r[6]:5d} {r[7]:8.1f}")


main()
sys.stdout.flush()
os._exit(0)
