# SPDX-License-Identifier: GPL-3.0-or-later
"""Reads an armature object into a Rig with bulk foreach_get reads."""
import numpy as np

from .errors import PinvikError
from .rig_model import AXES, Rig

IK_BOOLS = [f"lock_ik_{a}" for a in AXES] + [f"use_ik_limit_{a}" for a in AXES]
IK_FLOATS = [f"ik_{k}_{a}" for k in ("min", "max", "stiffness") for a in AXES] + ["ik_stretch"]


def read_array(collection, prop, n, dtype, width=1):
    """(n,) or (n, width) of `prop` over the collection's n items, in one foreach_get."""
    buf = np.empty(n * width, dtype=dtype)
    collection.foreach_get(prop, buf)
    return buf if width == 1 else buf.reshape(n, width)


def matrices(collection, prop, n):
    """(n, 4, 4) from a matrix property; foreach_get gives them column-major."""
    return read_array(collection, prop, n, np.float32, 16).reshape(n, 4, 4).transpose(0, 2, 1).astype(np.float64)


def check_armature(obj):
    """Refuses objects the solver must not touch, naming them."""
    if obj is None or obj.type != 'ARMATURE':
        raise PinvikError(f"'{getattr(obj, 'name', obj)}' is not an armature object")
    if obj.library is not None or obj.data.library is not None:
        raise PinvikError(f"Armature '{obj.name}' is linked from a library; make it local or override it first")
    if obj.mode == 'EDIT':
        raise PinvikError(f"Armature '{obj.name}' is in Edit Mode; switch to Pose Mode to solve")
    if obj.pose is None:
        raise PinvikError(f"Armature '{obj.name}' has no pose yet (it is in no scene); link it to a scene first")


def read_rig(obj):
    """The armature's bones, rest pose, current pose and IK settings."""
    check_armature(obj)
    bones, pose_bones = obj.data.bones, obj.pose.bones
    n = len(bones)
    if n == 0:
        raise PinvikError(f"Armature '{obj.name}' has no bones")
    names = [b.name for b in bones]
    if [p.name for p in pose_bones] != names:
        raise PinvikError(f"Armature '{obj.name}': pose bones and bones disagree; leave Edit Mode and retry")
    index = {name: i for i, name in enumerate(names)}
    parents = np.array([index[b.parent.name] if b.parent else -1 for b in bones], dtype=np.int64)
    if np.any(parents >= np.arange(n)):  # Blender lists parents first; keep the solver's promise honest
        raise PinvikError(f"Armature '{obj.name}': bones are not listed parents before children")

    inherit_rotation = read_array(bones, "use_inherit_rotation", n, bool)
    local_location = read_array(bones, "use_local_location", n, bool)
    inherit = {b.name: (bool(inherit_rotation[i]), b.inherit_scale, bool(local_location[i]))
               for i, b in enumerate(bones)
               if b.inherit_scale != 'FULL' or not inherit_rotation[i] or not local_location[i]}

    ik = {p: read_array(pose_bones, p, n, bool) for p in IK_BOOLS}
    ik.update({p: read_array(pose_bones, p, n, np.float64) for p in IK_FLOATS})
    return Rig(names=names, parents=parents, rest=matrices(bones, "matrix_local", n),
               lengths=read_array(bones, "length", n, np.float64), basis=matrices(pose_bones, "matrix_basis", n),
               ik=ik, inherit=inherit)
