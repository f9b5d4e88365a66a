"""Small rigs built in numpy, independent of the native code they test."""
import numpy as np
import pytest


def rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    x, y, z = axis
    c, s, C = np.cos(angle), np.sin(angle), 1 - np.cos(angle)
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


def random_rotation(rng):
    return rot(rng.normal(size=3), rng.uniform(0, np.pi))


def chain_rig(n=4, seed=0):
    """A connected serial chain with random rest directions (parents, rest, lengths)."""
    rng = np.random.default_rng(seed)
    parents = np.arange(-1, n - 1)
    lengths = rng.uniform(0.5, 1.0, n)
    rest = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        rest[i, :3, :3] = random_rotation(rng)
        if i:
            rest[i, :3, 3] = rest[i - 1, :3, 3] + rest[i - 1, :3, 1] * lengths[i - 1]
    return parents, rest, lengths


def numpy_fk(parents, rest, basis):
    """Blender's PoseBone.matrix, straight from blender-notes.md."""
    pose = np.empty_like(basis)
    for i, p in enumerate(parents):
        pose[i] = rest[i] @ basis[i] if p < 0 else pose[p] @ np.linalg.inv(rest[p]) @ rest[i] @ basis[i]
    return pose


def tail(pose, lengths, bone):
    return (pose[bone] @ np.array([0.0, lengths[bone], 0.0, 1.0]))[:3]


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
