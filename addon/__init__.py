# SPDX-License-Identifier: GPL-3.0-or-later
"""PinvIK: exact, fast inverse kinematics for Blender armatures (the add-on's table of contents)."""

bl_info = {
    "name": "PinvIK",
    "author": "PinvIK developers",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "3D Viewport > Sidebar > PinvIK",
    "description": "Solve and bake inverse kinematics with a native Jacobian solver",
    "category": "Animation",
    "support": "COMMUNITY",
}

import bpy  # noqa: E402

from . import native  # noqa: E402,F401  (bpy-free; reports a missing solver instead of failing)
from . import api, drag_operator, keymap, live_goals, ops, panel, pin_draw, pins, props, report_plot  # noqa: E402,F401

_CLASSES = (*props.CLASSES, *ops.CLASSES, *drag_operator.CLASSES, *panel.CLASSES)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.pinvik = bpy.props.PointerProperty(type=props.PINVIK_PG_settings)
    pins.register()
    keymap.register()
    pin_draw.register()
    live_goals.register()


def unregister():
    live_goals.unregister()
    pin_draw.unregister()
    keymap.unregister()
    pins.unregister()
    del bpy.types.Object.pinvik
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
