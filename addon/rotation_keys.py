# SPDX-License-Identifier: GPL-3.0-or-later
"""Rotation channels back to matrices (numpy, no bpy).

The other way, bases to continuous channel values and scales, is native (pinvik_core.rotation_channels,
basis_scales): a bake converts every key it writes.
"""
import numpy as np

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _quaternion_matrices(q):
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def _axis_rotations(axis, angle):
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros((len(angle), 3, 3))
    i, j, k = axis, (axis + 1) % 3, (axis + 2) % 3
    R[:, i, i] = 1
    R[:, j, j], R[:, j, k], R[:, k, j], R[:, k, k] = c, -s, s, c
    return R


def matrices(values, mode):
    """(F, 3, 3) rotations from (F, C) channel values in `mode`: the inverse of channel_values."""
    values = np.asarray(values, float)
    if mode == 'QUATERNION':
        return _quaternion_matrices(values)
    if mode == 'AXIS_ANGLE':
        half = 0.5 * values[:, 0]
        axis = values[:, 1:] / np.maximum(np.linalg.norm(values[:, 1:], axis=1, keepdims=True), 1e-300)
        return _quaternion_matrices(np.concatenate([np.cos(half)[:, None], axis * np.sin(half)[:, None]], 1))
    R = np.tile(np.eye(3), (len(values), 1, 1))
    for letter in mode:  # Blender's order "XYZ": X is applied first, so R = Rz Ry Rx
        a = _AXIS[letter]
        R = _axis_rotations(a, values[:, a]) @ R
    return R
