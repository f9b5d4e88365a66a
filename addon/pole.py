# SPDX-License-Identifier: GPL-3.0-or-later
"""IK pole targets as Blender's solver treats them (no bpy here).

Blender turns the solved chain about its root-to-goal axis until the chain root's "up" vector,
X cos(pole_angle) + Z sin(pole_angle) of the root bone, points at the pole as seen along that axis
(IK_QJacobianSolver::ConstrainPoleVector). The effector sits on that axis, so it stays put.
"""
import numpy as np

from .errors import PinvikError


def _rotations(axis, angle):
    """(F, 3, 3) rotations by `angle` (F,) about unit `axis` (F, 3) (Rodrigues)."""
    x, y, z = axis.T
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.stack([np.stack([c + x * x * C, x * y * C - z * s, x * z * C + y * s], -1),
                     np.stack([y * x * C + z * s, c + y * y * C, y * z * C - x * s], -1),
                     np.stack([z * x * C - y * s, z * y * C + x * s, c + z * z * C], -1)], 1)


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-300), n[..., 0] > 1e-12


def apply_pole(skel, basis, root, goal, pole, pole_angle, root_name="the chain root"):
    """`basis` with the chain below `root` turned towards `pole` (armature space). One pose (n,4,4) with
    goal and pole (3,), or frames (F,n,4,4) with (F,3) each, in one batch. The root's new basis comes
    from its turned pose as the root inherits (Skeleton.basis_from_pose), so every inheritance mode
    turns about the right axis. A root whose frame is unevenly scaled (it does not inherit rotation under
    an unevenly scaled parent) cannot turn rigidly by a rotation of its own: refused, naming it."""
    single = basis.ndim == 3
    if single:
        basis, goal, pole = basis[None], np.asarray(goal)[None], np.asarray(pole)[None]
    pose = skel.fk(basis)
    head = pose[:, root, :3, 3]
    lin = pose[:, root, :3, :3]
    axis, ok_axis = _unit(goal - head)
    x, ok_x = _unit(lin[:, :, 0])
    z, ok_z = _unit(lin[:, :, 2])
    up = x * np.cos(pole_angle) + z * np.sin(pole_angle)
    flat = lambda v: v - axis * np.einsum("fi,fi->f", axis, v)[:, None]  # noqa: E731
    up_p, ok_up = _unit(flat(up))
    pole_p, ok_pole = _unit(flat(pole - head))
    turn = np.arctan2(np.einsum("fi,fi->f", axis, np.cross(up_p, pole_p)), np.einsum("fi,fi->f", up_p, pole_p))
    turn = np.where(ok_axis & ok_x & ok_z & ok_up & ok_pole, turn, 0.0)  # degenerate frames stay as they are
    turned = pose.copy()  # the root turned about its head; its parent stays, so its frame does
    turned[:, root, :3, :3] = _rotations(axis, turn) @ pose[:, root, :3, :3]
    out = basis.copy()
    try:
        out[:, root, :3, :3] = skel.basis_from_pose(turned, [int(root)])[:, 0, :3, :3]
    except ValueError:  # a frame scaled to zero above the root: those frames stay as they are
        for f in range(len(out)):
            try:
                out[f, root, :3, :3] = skel.basis_from_pose(turned[f], [int(root)])[0, :3, :3]
            except ValueError:
                pass
    lin = out[:, root, :3, :3]
    R = lin / np.maximum(np.linalg.norm(lin, axis=1, keepdims=True), 1e-300)
    if np.abs(np.einsum("fji,fjk->fik", R, R) - np.eye(3)).max() > 1e-6:
        raise PinvikError(f"Bone '{root_name}' turns in an unevenly scaled frame (it does not inherit rotation "
                          "from an unevenly scaled parent), so no rotation of its own can turn its chain towards "
                          "the pole; scale its parent evenly, or let it inherit rotation")
    return out[0] if single else out
