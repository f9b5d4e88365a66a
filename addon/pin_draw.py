# SPDX-License-Identifier: GPL-3.0-or-later
"""Pins drawn in the 3D viewport: a ring at each pinned bone's tail (two rings when its rotation is
held too), on every armature in Pose Mode, for the bones it shows, so a user sees what a drag will hold."""
import math

import bpy
import gpu
from bpy_extras import view3d_utils
from gpu_extras.batch import batch_for_shader

from . import compat

COLOR = (1.0, 0.45, 0.1, 1.0)
RADIUS = 7.0  # px at UI scale 1
_handle = []


def _shader():
    # 4.0 renamed the 2D built-in shaders: '2D_UNIFORM_COLOR' (3.4) became 'UNIFORM_COLOR'.
    try:
        return gpu.shader.from_builtin('UNIFORM_COLOR')
    except (ValueError, TypeError):
        return gpu.shader.from_builtin('2D_UNIFORM_COLOR')


def _ring(center, radius, segments=20):
    return [(center[0] + radius * math.cos(2 * math.pi * i / segments),
             center[1] + radius * math.sin(2 * math.pi * i / segments)) for i in range(segments + 1)]


def _pin_lines(obj, region, rv3d, scale):
    """Line segments (region pixels) of the rings of the armature object's shown pinned bones."""
    lines = []
    mw = obj.matrix_world
    for pb in obj.pose.bones:
        pin = pb.pinvik_pin
        if not pin.pinned or not compat.bone_shown(pb):
            continue
        at = view3d_utils.location_3d_to_region_2d(region, rv3d, mw @ pb.tail)
        if at is None:
            continue
        for r in (RADIUS, RADIUS * 1.6) if pin.rotation else (RADIUS,):
            ring = _ring(at, r * scale)
            lines += [p for a, b in zip(ring, ring[1:]) for p in (a, b)]
        lines += [(at[0] - 3 * scale, at[1]), (at[0] + 3 * scale, at[1]),
                  (at[0], at[1] - 3 * scale), (at[0], at[1] + 3 * scale)]
    return lines


def _draw():
    context = bpy.context
    region, rv3d = context.region, context.region_data
    if region is None or rv3d is None or context.mode != 'POSE':
        return
    scale = context.preferences.system.ui_scale
    lines = []
    for obj in context.objects_in_mode:
        if obj.type == 'ARMATURE':
            lines += _pin_lines(obj, region, rv3d, scale)
    if not lines:
        return
    shader = _shader()
    batch = batch_for_shader(shader, 'LINES', {"pos": lines})
    gpu.state.line_width_set(2.0)
    shader.bind()
    shader.uniform_float("color", COLOR)
    batch.draw(shader)
    gpu.state.line_width_set(1.0)


def register():
    if not bpy.app.background:
        _handle.append(bpy.types.SpaceView3D.draw_handler_add(_draw, (), 'WINDOW', 'POST_PIXEL'))


def unregister():
    while _handle:
        bpy.types.SpaceView3D.draw_handler_remove(_handle.pop(), 'WINDOW')
