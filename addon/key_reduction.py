# SPDX-License-Identifier: GPL-3.0-or-later
"""Fewer keys within a position error (numpy, no bpy).

Keys at every frame are exact but heavy to edit. reduce() keeps the first and last frame and splits a
span at its worst frame while linear interpolation of the keyed channels between its two end keys
moves any effector more than `max_error` from where the full bake put it (Douglas-Peucker on the
effector paths, measured through FK of the interpolated channels).
"""
import numpy as np

from . import native, rotation_keys


def effector_points(skel, basis, targets, lengths):
    """(F, k, 3) effector positions of (F, n, 4, 4) bases (one native FK call for all frames)."""
    pose = skel.fk(basis)
    return np.stack([pose[:, t.bone, :3, 3] + (pose[:, t.bone, :3, 1] * lengths[t.bone] if t.use_tail else 0.0)
                     for t in targets], axis=1)


def interpolated_basis(basis, bones, columns, keys, frames_idx):
    """Bases at `frames_idx` with each bone's channels linearly interpolated between `keys`."""
    out = basis[frames_idx].copy()
    scales = native.require().basis_scales(out, bones)  # (F, bones, 3), kept as baked
    for j, (b, (mode, values)) in enumerate(zip(bones, columns)):
        interp = np.stack([np.interp(frames_idx, keys, values[keys, c]) for c in range(values.shape[1])], 1)
        R = rotation_keys.matrices(interp, mode)
        out[:, b, :3, :3] = R * scales[:, j, None, :]
    return out


def reduce(skel, basis, targets, lengths, bones, columns, max_error):
    """Sorted frame indices to key. bones: indices written; columns: (mode, (F, C) values) per bone."""
    F = len(basis)
    if F <= 2:
        return np.arange(F)
    reference = effector_points(skel, basis, targets, lengths)
    keep = {0, F - 1}
    spans = [(0, F - 1)]
    while spans:
        a, b = spans.pop()
        if b - a < 2:
            continue
        inner = np.arange(a + 1, b)
        points = effector_points(skel, interpolated_basis(basis, bones, columns, np.array([a, b]), inner),
                                 targets, lengths)
        err = np.linalg.norm(points - reference[inner], axis=2).max(axis=1)
        worst = int(np.argmax(err))
        if err[worst] > max_error:
            m = int(inner[worst])
            keep.add(m)
            spans += [(a, m), (m, b)]
    return np.array(sorted(keep))
