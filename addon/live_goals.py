# SPDX-License-Identifier: GPL-3.0-or-later
"""Live goals: an armature with the option on is solved again whenever a goal of an enabled target
(or a pole) moves, so existing targets can be posed by moving their goals.

It runs after each depsgraph update and compares each goal's world matrix with the one it last
solved for; only a goal that moved on the same frame starts a solve (a frame change is playback or
a bake, not a user moving a goal). PinvIK's own writes move no goal (a goal that follows its chain
is refused), so the update they cause finds nothing new and the handler never loops on itself.
"""
import bpy
import numpy as np
from bpy.app.handlers import persistent

from .errors import PinvikError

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
    """Takes the armature's goals as they are now as solved for (the option was just switched on)."""
    if obj.pinvik.live_goals:
        _seen[obj.as_pointer()] = (bpy.context.scene.frame_current,
                                   _goal_state(obj, bpy.context.evaluated_depsgraph_get()))
    else:
        _seen.pop(obj.as_pointer(), None)


def _same(a, b):
    return len(a) == len(b) and all((x is None and y is None) or (x is not None and y is not None
                                    and np.array_equal(x, y)) for x, y in zip(a, b))


@persistent
def on_depsgraph_update(scene, depsgraph):
    if _busy:
        return
    screen = getattr(bpy.context, "screen", None)
    playing = screen is not None and screen.is_animation_playing
    for obj in scene.objects:
        if obj.type != 'ARMATURE' or not obj.pinvik.live_goals or obj.mode == 'EDIT':
            continue
        state = _goal_state(obj, depsgraph)
        key, frame = obj.as_pointer(), scene.frame_current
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
def _forget(*_):
    _seen.clear()


def register():
    bpy.app.handlers.depsgraph_update_post.append(on_depsgraph_update)
    bpy.app.handlers.load_post.append(_forget)


def unregister():
    for handlers, fn in ((bpy.app.handlers.depsgraph_update_post, on_depsgraph_update),
                         (bpy.app.handlers.load_post, _forget)):
        if fn in handlers:
            handlers.remove(fn)
    _seen.clear()
