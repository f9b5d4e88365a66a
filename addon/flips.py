# SPDX-License-Identifier: GPL-3.0-or-later
"""Pops in a bake: a bone that turns a lot between two frames while its goals hardly move (no bpy here).

An IK solution can jump to another branch (an elbow flipping to the other side) when the goal barely
moved; on playback that is a pop. A bake lists, per baked bone, the frames where its rotation changes
by more than ANGLE radians from the frame before while every goal whose chain holds it moved less than
GOAL_MOVE of that chain's length.
"""
import numpy as np

ANGLE = 0.5       # radians between two consecutive frames (about 29 degrees)
GOAL_MOVE = 0.05  # of the chain's length between the same two frames


def _turns(R):
    """(F-1,) angle between consecutive rotations of (F, 3, 3)."""
    rel = np.einsum("fji,fjk->fik", R[:-1], R[1:])  # R_f^T R_{f+1}
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return np.arccos(cos)


def find(frames, basis, bones, names, chains, lengths, goals):
    """{bone name: [frames]} of the pops in a baked range.

    frames (F,); basis (F, n, 4, 4) the baked bases; bones: the indices of the baked bones;
    chains: per target, the bone indices its chain moves; lengths (n,); goals (F, k, 3) the goal
    positions in the armature's space."""
    out = {}
    if len(frames) < 2:
        return out
    bones = list(bones)
    A = basis[:, bones, :3, :3]  # only the baked bones' rotations are compared
    R = A / np.maximum(np.linalg.norm(A, axis=-2, keepdims=True), 1e-300)  # scale out of each column
    moved = np.linalg.norm(np.diff(goals, axis=0), axis=-1)  # (F-1, k)
    for j, b in enumerate(bones):
        holders = [t for t, chain in enumerate(chains) if b in chain]
        if not holders:
            continue
        still = np.all(np.stack([moved[:, t] < GOAL_MOVE * max(float(np.sum(lengths[chains[t]])), 1e-9)
                                 for t in holders]), axis=0)
        hits = np.flatnonzero((_turns(R[:, j]) > ANGLE) & still)
        if len(hits):
            out[names[b]] = [float(frames[f + 1]) for f in hits]
    return out
