"""addon/rotation_keys.py needs only numpy: channel values against rotations built independently."""
import importlib.util
import pathlib

import numpy as np
import pytest

from conftest import random_rotation, rot

_spec = importlib.util.spec_from_file_location(
    "rotation_keys", pathlib.Path(__file__).resolve().parents[2] / "addon" / "rotation_keys.py")
rk = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rk)


def bases(rotations, scale=(1.0, 1.0, 1.0)):
    b = np.tile(np.eye(4), (len(rotations), 1, 1))
    b[:, :3, :3] = np.asarray(rotations) * np.asarray(scale)
    return b


def quat_matrix(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("mode", ['QUATERNION', 'AXIS_ANGLE', *rk.EULER_ORDERS])
@pytest.mark.parametrize("scale", [(0.5, 2.0, 1.5), (-0.5, -2.0, -1.5)])  # the second one mirrored
def test_channel_values_give_back_the_rotation(mode, scale, rng):
    R = np.array([random_rotation(rng) for _ in range(40)])
    values = rk.channel_values(bases(R, scale=scale), mode)
    if mode == 'QUATERNION':
        back = np.array([quat_matrix(q) for q in values])
    elif mode == 'AXIS_ANGLE':
        back = np.array([rot(v[1:], v[0]) for v in values])
    else:  # Blender's order "XYZ": X first, so R = Rz @ Ry @ Rx
        back = []
        for v in values:
            m = np.eye(3)
            for letter in mode:
                a = "XYZ".index(letter)
                m = rot(np.eye(3)[a], v[a]) @ m
            back.append(m)
    np.testing.assert_allclose(back, R, atol=1e-12)
    np.testing.assert_allclose(rk.matrices(values, mode), R, atol=1e-12)


def test_quaternions_keep_the_sign_of_the_frame_before():
    angles = np.linspace(0.0, 4 * np.pi, 200)  # two full turns: q passes through both hemispheres
    R = np.array([rot((0.3, 1.0, 0.2), a) for a in angles])
    q = rk.channel_values(bases(R), 'QUATERNION', previous=np.array([-1.0, 0, 0, 0]))
    assert q[0, 0] < 0
    assert (np.einsum("ij,ij->i", q[1:], q[:-1]) > 0).all()


@pytest.mark.parametrize("order", rk.EULER_ORDERS)
def test_eulers_are_unwrapped_across_pi(order):
    axis = np.eye(3)["XYZ".index(order[0])]
    angles = np.linspace(0.0, 3 * np.pi, 120)  # passes pi, where principal angles jump by 2 pi
    e = rk.channel_values(bases([rot(axis, a) for a in angles]), order, previous=(0.0, 0.0, 0.0))
    assert np.abs(np.diff(e, axis=0)).max() < 0.2
    np.testing.assert_allclose(e[:, "XYZ".index(order[0])], angles, atol=1e-9)
