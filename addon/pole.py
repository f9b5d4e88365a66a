# SPDX-License-Identifier: GPL-3.0-or-later
"""IK pole targets as Blender's solver treats them (no bpy here).

Blender turns the solved chain about its root-to-goal axis until the chain root's "up" vector,
X cos(pole_angle) + Z sin(pole_angle) of the root bone, points at the pole as seen along that axis
(IK_QJacobianSolver::ConstrainPoleVector). The effector sits on that axis, so it stays put.
"""
import numpy as np


def _rotation(axis, angle):
    x, y, z = axis
    c, s, C = np.cos(angle), np.sin(angle), 1.0 - np.cos(angle)
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else None


def apply_pole(skel, rest, basis, root, goal, pole, pole_angle):
    """`basis` with the chain below `root` turned towards `pole` (all in armature space)."""
    pose = skel.fk(basis)
    head = pose[root, :3, 3]
    axis = _unit(goal - head)
    lin = pose[root, :3, :3]
    x, z = _unit(lin[:, 0]), _unit(lin[:, 2])
    if axis is None or x is None or z is None:
        return basis
    up = x * np.cos(pole_angle) + z * np.sin(pole_angle)
    up_p, pole_p = _unit(up - axis * axis.dot(up)), _unit((pole - head) - axis * axis.dot(pole - head))
    if up_p is None or pole_p is None:
        return basis
    turn = np.arctan2(axis.dot(np.cross(up_p, pole_p)), up_p.dot(pole_p))
    # The root's parent frame P: pose = P @ basis, so the basis rotation becomes P^-1 Q P R.
    parent = skel.parents[root]
    P = rest[root] if parent < 0 else pose[parent] @ np.linalg.inv(rest[parent]) @ rest[root]
    A = P[:3, :3]
    out = basis.copy()
    out[root, :3, :3] = np.linalg.solve(A, _rotation(axis, turn) @ A @ basis[root, :3, :3])
    return out
