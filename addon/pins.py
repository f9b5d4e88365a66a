# SPDX-License-Identifier: GPL-3.0-or-later
"""Pins: pose bones whose tail (and optionally rotation) a drag holds where it is in world space.

A pin lives on the pose bone (PoseBone.pinvik_pin), so it is saved with the file and survives a
rename of the bone.
"""
import bpy
from bpy.props import BoolProperty

from .errors import PinvikError, require_bool
from .rig_read import check_armature


class PINVIK_PG_pin(bpy.types.PropertyGroup):
    """A pose bone's pin."""
    pinned: BoolProperty(name="Pinned", default=False,
                         description="Hold this bone's tail where it is while other bones are dragged")
    rotation: BoolProperty(name="Pin Rotation", default=False,
                           description="Hold the bone's rotation too, not only its tail")


def pinned(obj):
    """{bone name: rotation held} of the armature object's pinned bones, in bone order."""
    return {pb.name: pb.pinvik_pin.rotation for pb in obj.pose.bones if pb.pinvik_pin.pinned}


def set_pin(obj, bone, state=True, rotation=False):
    """Pins (or unpins) the bone `bone` of the armature object; PinvikError names what is wrong."""
    check_armature(obj)
    pb = obj.pose.bones.get(bone) if isinstance(bone, str) else None
    if pb is None:
        raise PinvikError(f"Armature '{obj.name}' has no bone {bone!r} to pin")
    for name, value in (("state", state), ("rotation", rotation)):
        require_bool(name, value)
    pb.pinvik_pin.pinned = bool(state)
    pb.pinvik_pin.rotation = bool(state) and bool(rotation)


def unpin_all(obj):
    """Unpins every bone of the armature object; returns how many were pinned."""
    check_armature(obj)
    count = 0
    for pb in obj.pose.bones:
        count += pb.pinvik_pin.pinned
        pb.pinvik_pin.pinned = pb.pinvik_pin.rotation = False
    return count


def register():
    bpy.utils.register_class(PINVIK_PG_pin)
    bpy.types.PoseBone.pinvik_pin = bpy.props.PointerProperty(type=PINVIK_PG_pin)


def unregister():
    del bpy.types.PoseBone.pinvik_pin
    bpy.utils.unregister_class(PINVIK_PG_pin)
