# SPDX-License-Identifier: GPL-3.0-or-later
"""Goal (and pole) matrices of targets at the current frame, in the armature's space."""
import numpy as np

from .errors import PinvikError


def world_matrix(depsgraph, obj, bone_name, what):
    ob = obj.evaluated_get(depsgraph)
    m = np.array(ob.matrix_world, dtype=np.float64)
    if bone_name:
        if obj.type != 'ARMATURE' or bone_name not in ob.pose.bones:
            raise PinvikError(f"{what}: '{obj.name}' has no bone '{bone_name}'")
        m = m @ np.array(ob.pose.bones[bone_name].matrix, dtype=np.float64)
    return m


def armature_space(depsgraph, armature, obj, bone_name, what, world=None):
    """The goal's 4x4 in the armature's space (its object transform taken out). `world(obj)`, when
    given, is the world matrix of a goal that is no bone, instead of the depsgraph's."""
    if obj is None:
        raise PinvikError(f"{what} has no goal object (was it deleted?)")
    arm = np.array(armature.evaluated_get(depsgraph).matrix_world, dtype=np.float64)
    goal = world(obj) if world is not None and not bone_name else world_matrix(depsgraph, obj, bone_name, what)
    try:
        m = np.linalg.solve(arm, goal)
    except np.linalg.LinAlgError:
        raise PinvikError(f"Armature '{armature.name}' has a singular object transform (a scale of 0 on "
                          "some axis?), so no goal can be put in its space") from None
    if not np.isfinite(m).all():
        raise PinvikError(f"{what}: the goal '{obj.name}' has a non-finite transform")
    return m


def rotation_of(m):
    """The nearest rotation to a goal's 3x3 (goals may be scaled or sheared by their parents); any
    leading dimensions are kept, so whole frame ranges convert at once."""
    u, _, vt = np.linalg.svd(m[..., :3, :3])
    flip = np.where(np.linalg.det(u @ vt) < 0, -1.0, 1.0)
    u = u.copy()
    u[..., :, 2] *= flip[..., None]
    return u @ vt
