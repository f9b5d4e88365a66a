# SPDX-License-Identifier: GPL-3.0-or-later
"""Live goals: an armature with the option on is solved again whenever a goal of an enabled target
(or a pole) moves, so existing targets can be posed by moving their goals.

It runs after each depsgraph update and compares each goal's world matrix with the one it last
solved for; only a goal that moved on the same frame starts a solve (a frame change is playback or
a bake, not a user moving a goal). PinvIK's own writes move no goal (a goal that follows its chain
is refused), so the update they cause finds nothing new and the handler never loops on itself.
Only the armatures with the option on are looked at (a list kept when it is switched, and taken
afresh from the file on load and undo, or when objects are added), so a scene without them pays
nothing per update. An armature being dragged is left to the drag.

A user moves a goal with a transform (G, R, a gizmo) that ends in a confirm or a cancel: the solves it
causes are one interaction. It keys (with auto-keying) only once the transform is over, and when the
goals are back where they were at its start (a cancel) the pose is put back bit for bit, with no key.
Blender 4.2+ tells whether a transform still runs (Window.modal_operators); in 3.4, which cannot tell,
every update is an interaction of its own (keyed at once, as before).
"""
import bpy
import numpy as np
from bpy.app.handlers import persistent

from . import compat
from .errors import PinvikError

_live = {}     # armature pointer -> the armature object, for those with the option on
_seen = {}     # armature pointer -> (frame, goal matrices) last solved for (or first seen)
_open = {}     # armature pointer -> _Interaction under way
_counted = [-1]  # len(bpy.data.objects) at the last look: a change (a duplicate, an append) rescans
_busy = []     # non-empty while this module's own solve runs
solves = []    # (armature name, frame) of each solve started here, for tests and the curious


class _Interaction:
    """The goals, and the channels of the bones the enabled targets' chains hold, as they were when a
    transform began moving the goals; and the bones the solves since then wrote (only chain bones)."""

    def __init__(self, obj, state):
        from .drag import saved_channels
        self.state = state
        self.frame = bpy.context.scene.frame_current
        self.saved = {pb.name: saved_channels(pb) for pb in _chain_bones(obj)}
        self.written = set()


def _chain_bones(obj):
    """The pose bones the armature's enabled targets may turn: each effector and the ancestors its chain
    length reaches (all of them for 0; the effector's parent's chain too, for a head target)."""
    out = {}
    for t in obj.pinvik.targets:
        pb = obj.pose.bones.get(t.bone) if t.enabled else None
        count = 0
        while pb is not None and (t.chain_count == 0 or count <= t.chain_count):
            out[pb.name] = pb
            pb, count = pb.parent, count + 1
    return list(out.values())


def _keying(obj):
    return bpy.context.scene.tool_settings.use_keyframe_insert_auto or obj.pinvik.insert_keyframes


# The modal operators that move goals as a user does: transforms (G, R, S and their tools) and gizmos.
_MOVERS = ("TRANSFORM_OT_", "GIZMOGROUP_OT_")


def _transform_running():
    """Whether some window runs a transform (or gizmo) a user is making; None when this Blender cannot
    tell (before 4.2). Other modal operators (a file browser, a screencast add-on) do not count."""
    wm = bpy.context.window_manager
    if wm is None:
        return False
    names = compat.modal_operator_ids(wm)
    return None if names is None else any(name.startswith(_MOVERS) for name in names)


def _goal_state(obj, depsgraph):
    from .goals import world_matrix
    out = []
    for t in obj.pinvik.targets:
        if not t.enabled:
            continue
        for goal, bone in ((t.goal, t.goal_bone), (t.pole, t.pole_bone)):
            try:
                out.append(world_matrix(depsgraph, goal, bone, "") if goal is not None else None)
            except PinvikError:
                out.append(None)
    return out


def remember(obj):
    """Takes the armature's goals as they are now as solved for (the option was just switched on), or
    stops watching it (switched off)."""
    if obj.pinvik.live_goals:
        _live[obj.as_pointer()] = obj
        _seen[obj.as_pointer()] = (bpy.context.scene.frame_current,
                                   _goal_state(obj, bpy.context.evaluated_depsgraph_get()))
    else:
        _live.pop(obj.as_pointer(), None)
        _seen.pop(obj.as_pointer(), None)
        _open.pop(obj.as_pointer(), None)


def _same(a, b):
    return len(a) == len(b) and all((x is None and y is None) or (x is not None and y is not None
                                    and np.array_equal(x, y)) for x, y in zip(a, b))


@persistent
def on_depsgraph_update(scene, depsgraph):
    if _busy:
        return
    if len(bpy.data.objects) != _counted[0]:
        _look_for_new()
    if not _live:
        return
    from .drag import dragging
    screen = getattr(bpy.context, "screen", None)
    playing = screen is not None and screen.is_animation_playing
    for key, obj in list(_live.items()):
        try:
            on = obj.pinvik.live_goals
        except ReferenceError:  # the armature was deleted
            on = False
        if not on:
            _live.pop(key, None)
            _open.pop(key, None)
            continue
        if scene.objects.get(obj.name) != obj or obj.mode == 'EDIT' or dragging(obj):
            continue
        state = _goal_state(obj, depsgraph)
        frame = scene.frame_current
        before = _seen.get(key)
        _seen[key] = (frame, state)
        if before is None or playing or before[0] != frame or _same(before[1], state):
            continue
        _solve(key, obj, frame, before[1], state)
    if _open:
        _finish_when_over()


def _solve(key, obj, frame, before, state):
    from . import api
    from .drag import restore_channels
    _busy.append(obj.name)
    try:
        act = _open.get(key) or _open.setdefault(key, _Interaction(obj, before))
        if _same(act.state, state):  # back where the transform began (a cancel): the pose as it was
            for name in act.written:
                restore_channels(obj.pose.bones[name], act.saved[name])
            act.written.clear()
        else:
            act.written.update(api.solve_pose(obj, insert_keyframes=False, keys_later=_keying(obj)).bones)
            solves.append((obj.name, frame))
    except PinvikError as exc:
        print(f"PinvIK live goals on '{obj.name}': {exc}")
    finally:
        _busy.clear()


def _finish_when_over():
    """Ends the interactions once no transform runs: now, or from a timer that looks every 0.1 s."""
    running = _transform_running()
    if not running:
        finish()
    elif not bpy.app.timers.is_registered(_poll):
        bpy.app.timers.register(_poll, first_interval=0.1)


def _poll():
    if _transform_running():
        return 0.1
    finish(undo_step=True)
    return None


def finish(undo_step=False):
    """Ends every interaction under way: with auto-keying (or the armature's Insert Keyframes), keys the
    bones its solves left changed; `undo_step` (from the timer, after the transform's own undo step)
    makes the keys an undo step of their own."""
    from . import keyframes
    from .drag import saved_channels
    for key, act in list(_open.items()):
        obj = _live.get(key)
        del _open[key]
        try:
            if obj is None or not _keying(obj):
                continue
            if bpy.context.scene.frame_current != act.frame:  # the frame changed under it: that pose is gone
                continue
            bones = [obj.pose.bones[n] for n in sorted(act.written) if saved_channels(obj.pose.bones[n]) != act.saved[n]]
            keyframes.check_writable(obj, [c for pb in bones for c in keyframes.rotation_channels(
                pb.name, pb.rotation_mode)])
            _busy.append(obj.name)
            try:
                keyframes.key_rotations_now(obj, bones)
                if bones and undo_step:
                    _undo_push()
            finally:
                _busy.clear()
        except (PinvikError, ReferenceError) as exc:
            print(f"PinvIK live goals: no keys written: {exc}")


def _undo_push():
    try:
        bpy.ops.ed.undo_push(message="PinvIK Live Goals Keys")
    except RuntimeError as exc:  # no window to push in: the keys join the next undo step
        print(f"PinvIK live goals: keys written without an undo step of their own ({exc})")


def _look_for_new():
    """Watches the armatures with the option on that are not watched yet (a duplicate, an append)."""
    _counted[0] = len(bpy.data.objects)
    for obj in bpy.data.objects:
        if obj.type == 'ARMATURE' and obj.as_pointer() not in _live and obj.pinvik.live_goals and obj.library is None:
            remember(obj)


@persistent
def _rescan(*_):
    """After a load, undo or redo every object is another Python object: the list is taken afresh, each
    armature's goals as they are then taken as solved for."""
    _seen.clear()
    _live.clear()
    _open.clear()
    _look_for_new()


_HANDLERS = ((bpy.app.handlers.depsgraph_update_post, on_depsgraph_update), (bpy.app.handlers.load_post, _rescan),
             (bpy.app.handlers.undo_post, _rescan), (bpy.app.handlers.redo_post, _rescan))


def register():
    for handlers, fn in _HANDLERS:
        handlers.append(fn)
    try:  # enabled on a file in use: its live armatures are watched from now (at startup, load_post does it)
        _rescan()
    except AttributeError:  # bpy.data is not there yet while Blender starts
        _counted[0] = -1


def unregister():
    for handlers, fn in _HANDLERS:
        if fn in handlers:
            handlers.remove(fn)
    if bpy.app.timers.is_registered(_poll):
        bpy.app.timers.unregister(_poll)
    _seen.clear()
    _live.clear()
    _open.clear()
