# SPDX-License-Identifier: GPL-3.0-or-later
"""Writes solved bases into pose bones, each in its own rotation mode, continuous with its current value."""
from mathutils import Matrix, Quaternion


def write_rotation(pose_bone, basis):
    """Sets the rotation (and scale, which stretch may change) of `basis`; location stays the user's."""
    _, q, scale = Matrix(basis.tolist()).decompose()
    mode = pose_bone.rotation_mode
    if mode == 'QUATERNION':
        q.make_compatible(pose_bone.rotation_quaternion)  # no sign flip against the current value
        pose_bone.rotation_quaternion = q
    elif mode == 'AXIS_ANGLE':
        angle, *axis = pose_bone.rotation_axis_angle
        q.make_compatible(Quaternion(axis, angle))
        axis, angle = q.to_axis_angle()
        pose_bone.rotation_axis_angle = (angle, *axis)
    else:  # an Euler order: the angles nearest the current ones, no 2 pi jumps
        pose_bone.rotation_euler = q.to_matrix().to_euler(mode, pose_bone.rotation_euler)
    if (scale - pose_bone.scale).length > 1e-6:
        pose_bone.scale = scale


def rotation_values(pose_bone):
    """The bone's rotation channel values in its mode, as keyed."""
    mode = pose_bone.rotation_mode
    if mode == 'QUATERNION':
        return list(pose_bone.rotation_quaternion)
    if mode == 'AXIS_ANGLE':
        return list(pose_bone.rotation_axis_angle)
    return list(pose_bone.rotation_euler)
