# SPDX-License-Identifier: GPL-3.0-or-later
"""Rotation channel values for whole frame ranges, continuous across frames (numpy, no bpy).

Quaternions keep the sign of the previous frame, Euler angles are unwrapped so no channel jumps by
2 pi, axis-angle follows the sign-continuous quaternion: what keys need to interpolate cleanly.
"""
import numpy as np

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def rotations(basis):
    """(F, 3, 3) rotation of (F, 4, 4) bases (columns divided by their scale)."""
    lin = basis[:, :3, :3]
    scale = np.sqrt(np.einsum("fij,fij->fj", lin, lin))  # (F, 3): column norms
    # det as the triple product of the columns: np.linalg.det costs 30x more on many 3x3s
    det = np.einsum("fi,fi->f", lin[:, :, 0], np.cross(lin[:, :, 1], lin[:, :, 2]))
    sign = np.where(det < 0, -1.0, 1.0)[:, None]
    return lin / (scale * sign)[:, None, :], scale * sign


def quaternions(R, previous=None):
    """(F, 4) w, x, y, z of (F, 3, 3) rotations, each frame's sign nearest the one before."""
    F = len(R)
    q = np.empty((F, 4))
    t = np.trace(R, axis1=1, axis2=2)
    # Shepperd's method: pick the largest of w, x, y, z to divide by.
    cand = np.stack([t, R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    k = np.argmax(cand, axis=1)
    for case in range(4):
        m = k == case
        if not m.any():
            continue
        r = R[m]
        if case == 0:
            s = np.sqrt(1.0 + t[m]) * 2
            q[m] = np.stack([0.25 * s, (r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
                             (r[:, 1, 0] - r[:, 0, 1]) / s], axis=1)
        else:
            i = case - 1
            j, l = (i + 1) % 3, (i + 2) % 3
            s = np.sqrt(1.0 + r[:, i, i] - r[:, j, j] - r[:, l, l]) * 2
            out = np.empty((m.sum(), 4))
            out[:, 0] = (r[:, l, j] - r[:, j, l]) / s
            out[:, 1 + i] = 0.25 * s
            out[:, 1 + j] = (r[:, j, i] + r[:, i, j]) / s
            out[:, 1 + l] = (r[:, l, i] + r[:, i, l]) / s
            q[m] = out
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return continuous_quaternions(q, previous)


def continuous_quaternions(q, previous=None):
    """Flips signs so each quaternion lies in the hemisphere of the one before (and of `previous`)."""
    q = q.copy()
    if len(q) == 0:
        return q
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    flips = np.concatenate([[False], dots < 0])
    if previous is not None and np.dot(q[0], previous) < 0:
        flips[0] = True
    q[np.cumsum(flips) % 2 == 1] *= -1
    return q


_AXIS = {"X": 0, "Y": 1, "Z": 2}


def eulers(R, order, previous=None):
    """(F, 3) Euler angles (x, y, z as Blender stores them) for `order`, unwrapped across frames."""
    i, j, k = (_AXIS[c] for c in order)
    parity = 1.0 if (j - i) % 3 == 1 else -1.0  # even permutations (XYZ, YZX, ZXY)
    # R = R_k(c) R_j(b) R_i(a) for Blender's order "ijk" (the first letter is applied first).
    b = np.arcsin(np.clip(-parity * R[:, k, i], -1.0, 1.0))
    a = np.arctan2(parity * R[:, k, j], R[:, k, k])
    c = np.arctan2(parity * R[:, j, i], R[:, i, i])
    out = np.empty((len(R), 3))
    out[:, i], out[:, j], out[:, k] = a, b, c
    if previous is not None:
        out = np.vstack([np.asarray(previous, float)[None], out])
    out = np.unwrap(out, axis=0)
    return out[1:] if previous is not None else out


def axis_angles(q):
    """(F, 4) angle, x, y, z from sign-continuous quaternions (angle in [0, 2 pi))."""
    w = np.clip(q[:, 0], -1.0, 1.0)
    angle = 2.0 * np.arccos(w)
    v = q[:, 1:]
    n = np.linalg.norm(v, axis=1, keepdims=True)
    axis = np.where(n > 1e-12, v / np.maximum(n, 1e-300), np.array([0.0, 1.0, 0.0]))
    return np.concatenate([angle[:, None], axis], axis=1)


def channel_values(basis, mode, previous=None):
    """(F, C) rotation channel values of one bone over F frames of (F, 4, 4) bases, in `mode`."""
    return rotation_values(rotations(basis)[0], mode, previous)


def rotation_values(R, mode, previous=None):
    """(F, C) channel values in `mode` of (F, 3, 3) rotations, continuous with `previous`."""
    if mode == 'QUATERNION':
        return quaternions(R, previous)
    if mode == 'AXIS_ANGLE':
        return axis_angles(quaternions(R))
    if mode in EULER_ORDERS:
        return eulers(R, mode, previous)
    raise ValueError(f"unknown rotation mode '{mode}'")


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
