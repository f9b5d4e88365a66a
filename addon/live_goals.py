# SPDX-License-Identifier: GPL-3.0-or-later
"""Live goals: an armature with the option on is solved again whenever a goal of an enabled target
(or a pole) moves, so existing targets can be posed by moving their goals.

It runs after each depsgraph update and compares each goal's world matrix with the one it last
solved for; only a goal that moved on the same frame starts a solve (a frame change is playback or
a bake, not a user moving a goal). PinvIK's own writes move no goal (a goal that follows its chain
is refused), so the update they cause finds nothing new and the handler never loops on itself.
Only the armatures with the option on are looked at (a list kept when it is switched, and taken
afresh from the file on load and undo), so a scene without them pays nothing per update.
"""
import bpy
import numpy as np
from bpy.app.handlers import persistent

from .errors import PinvikError

_live = {}     # armature pointer -> the armature object, for those with the option on
_seen = {}     # armature pointer -> (frame, goal matrices) last solved for (or first seen)
_busy = []     # non-empty while this module's own solve runs
solves = []    # (armature name, frame) of each solve started here, for tests and the curious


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


def _same(a, b):
    return len(a) == len(b) and all((x is None and y is None) or (x is not None and y is not None
                                    and np.array_equal(x, y)) for x, y in zip(a, b))


@persistent
def on_depsgraph_update(scene, depsgraph):
    if _busy or not _live:
        return
    screen = getattr(bpy.context, "screen", None)
    playing = screen is not None and screen.is_animation_playing
    for key, obj in list(_live.items()):
        try:
            on = obj.pinvik.live_goals
        except ReferenceError:  # the armature was deleted
            on = False
        if not on:
            _live.pop(key, None)
            continue
        if scene.objects.get(obj.name) != obj or obj.mode == 'EDIT':
            continue
        state = _goal_state(obj, depsgraph)
        frame = scene.frame_current
        before = _seen.get(key)
        _seen[key] = (frame, state)
        if before is None or playing or before[0] != frame or _same(before[1], state):
            continue
        _solve(obj, scene, frame)


def _solve(obj, scene, frame):
    from . import api
    _busy.append(obj.name)
    try:
        key = scene.tool_settings.use_keyframe_insert_auto or obj.pinvik.insert_keyframes
        api.solve(obj, insert_keyframes=key)
        solves.append((obj.name, frame))
    except PinvikError as exc:
        print(f"PinvIK live goals on '{obj.name}': {exc}")
    finally:
        _busy.clear()


@persistent
def _rescan(*_):
    """After a load, undo or redo every object is another Python object: the list is taken afresh, each
    armature's goals as they are then taken as solved for."""
    _seen.clear()
    _live.clear()
    for obj in bpy.data.objects:
        if obj.type == 'ARMATURE' and obj.pinvik.live_goals:
            remember(obj)


_HANDLERS = ((bpy.app.handlers.depsgraph_update_post, on_depsgraph_update), (bpy.app.handlers.load_post, _rescan),
             (bpy.app.handlers.undo_post, _rescan), (bpy.app.handlers.redo_post, _rescan))


def register():
    for handlers, fn in _HANDLERS:
        handlers.append(fn)


def unregister():
    for handlers, fn in _HANDLERS:
        if fn in handlers:
            handlers.remove(fn)
    _seen.clear()
    _live.clear()
