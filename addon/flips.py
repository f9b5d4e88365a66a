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


def find(frames, turns, bones, names, chains, lengths, goals):
    """{bone name: [frames]} of the pops in a baked range.

    frames (F,); turns (F-1, len(bones)) the angle each of the baked `bones` turns between frames
    (pinvik_core.frame_turns of the baked bases); chains: per target, the bone indices its chain
    moves; lengths (n,); goals (F, k, 3) the goal positions in the armature's space."""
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
