# SPDX-License-Identifier: GPL-3.0-or-later
"""Pops in a bake: a bone that turns a lot between two frames while its goals hardly move (no bpy here).

An IK solution can jump to another branch (an elbow flipping to the other side) when the goal barely
moved; on playback that is a pop. A bake lists, per baked bone, the frames where it turns by more than
ANGLE radians from the frame before, in the space of what its chain hangs from, while every goal whose
chain holds it moved less than GOAL_MOVE of that chain's length.

Measured in the chain's space, not in the bone's own basis: that is the turn an animator sees, and a
bone whose parent turns one way and itself the other has not popped. It also keeps out the motion the
goals do ask for: a straight two-bone limb whose goal comes 5% of its length closer must bend by about
0.64 rad at the joint, but each bone then turns by only about half that in the limb's space.
"""
import numpy as np

ANGLE = 0.5       # radians between two consecutive frames (about 29 degrees)
GOAL_MOVE = 0.05  # of the chain's length between the same two frames


def anchors(parents, chains):
    """{bone: the bone its chains hang from (-1: the armature)} for every bone of `chains` (per target,
    bone indices, effector first): the parent of the highest chain top among the chains that hold it."""
    def depth(b):
        d = 0
        while parents[b] >= 0:
            b, d = parents[b], d + 1
        return d

    out = {}  # bone -> (depth of the highest top holding it, that top)
    for chain in chains:
        top = (depth(chain[-1]), chain[-1])
        for b in chain:
            if b not in out or top[0] < out[b][0]:
                out[b] = top
    return {b: int(parents[top]) for b, (_, top) in out.items()}


def _rotations(m):
    """The nearest rotation to each 4x4's linear part in m (..., 4, 4), negated on a negative determinant
    (Blender negates all three sizes): pinvik_core's orthonormalize, so that a parent's non-uniform scale,
    which shears a pose, is not read as a turn."""
    u, _, vt = np.linalg.svd(m[..., :3, :3])
    r = u @ vt
    return np.where(np.linalg.det(r)[..., None, None] < 0, -r, r)


def in_anchor_space(poses, bones, anchor_of):
    """(F, len(bones), 4, 4): the rotation of each of `bones` in that of its anchor (anchor_of[bone], -1:
    the armature), from armature-space poses (F, n, 4, 4): R_anchor^T R_bone, as Skeleton.frame_turns
    measures the bake's own bases."""
    poses, bones = np.asarray(poses, np.float64), list(bones)
    own = _rotations(poses[:, bones])
    frame = np.broadcast_to(np.eye(3), own.shape).copy()
    held = [j for j, b in enumerate(bones) if anchor_of.get(b, -1) >= 0]
    if held:
        frame[:, held] = _rotations(poses[:, [anchor_of[bones[j]] for j in held]])
    out = np.broadcast_to(np.eye(4), own.shape[:2] + (4, 4)).copy()
    out[..., :3, :3] = np.swapaxes(frame, -1, -2) @ own
    return out


def find(frames, turns, bones, names, chains, lengths, goals):
    """{bone name: [frames]} of the pops in a baked range.

    frames (F,); turns (F-1, len(bones)) the angle each of the baked `bones` turns between frames in its
    anchor's space (Skeleton.frame_turns of the baked bases; pinvik_core.frame_turns of in_anchor_space
    of evaluated poses); chains: per target, the bone indices its chain moves; lengths (n,); goals
    (F, k, 3) the goal positions in the armature's space."""
    out = {}
    if len(frames) < 2:
        return out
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
