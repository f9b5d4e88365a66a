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
    """(F-1, B) angle between consecutive rotations of (F, B, 3, 3)."""
    trace = np.einsum("fbji,fbji->fb", R[:-1], R[1:])  # tr(R_f^T R_{f+1})
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))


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
    norms = np.sqrt(np.einsum("fbij,fbij->fbj", A, A))[:, :, None, :]  # a tenth of np.linalg.norm's cost
    R = A / np.maximum(norms, 1e-300)  # scale out of each column
    turns = _turns(R)  # (F-1, B), all bones at once
    moved = np.linalg.norm(np.diff(goals, axis=0), axis=-1)  # (F-1, k)
    small = np.stack([moved[:, t] < GOAL_MOVE * max(float(np.sum(lengths[c])), 1e-9) for t, c in enumerate(chains)],
                     axis=1) if chains else np.zeros((len(frames) - 1, 0), dtype=bool)
    for j, b in enumerate(bones):
        holders = [t for t, chain in enumerate(chains) if b in chain]
        if not holders:
            continue
        hits = np.flatnonzero((turns[:, j] > ANGLE) & small[:, holders].all(axis=1))
        if len(hits):
            out[names[b]] = [float(frames[f + 1]) for f in hits]
    return out
