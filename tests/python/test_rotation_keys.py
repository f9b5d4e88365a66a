"""Bases to channel values (pinvik_core.rotation_channels) and back (addon/rotation_keys.py, numpy
only), against rotations built independently."""
import importlib.util
import pathlib

import numpy as np
import pinvik_core as pk
import pytest

from conftest import random_rotation, rot

_spec = importlib.util.spec_from_file_location(
    "rotation_keys", pathlib.Path(__file__).resolve().parents[2] / "addon" / "rotation_keys.py")
rk = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rk)


def channel_values(basis, mode, previous=None):
    """One bone's (F, C) values of (F, 4, 4) bases."""
    return pk.rotation_channels(basis[:, None], None, mode, None if previous is None else np.asarray(previous)[None])[:, 0]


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
    values = channel_values(bases(R, scale=scale), mode)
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
    q = channel_values(bases(R), 'QUATERNION', previous=np.array([-1.0, 0, 0, 0]))
    assert q[0, 0] < 0
    assert (np.einsum("ij,ij->i", q[1:], q[:-1]) > 0).all()


@pytest.mark.parametrize("order", rk.EULER_ORDERS)
def test_eulers_are_unwrapped_across_pi(order):
    axis = np.eye(3)["XYZ".index(order[0])]
    angles = np.linspace(0.0, 3 * np.pi, 120)  # passes pi, where principal angles jump by 2 pi
    e = channel_values(bases([rot(axis, a) for a in angles]), order, previous=(0.0, 0.0, 0.0))
    assert np.abs(np.diff(e, axis=0)).max() < 0.2
    np.testing.assert_allclose(e[:, "XYZ".index(order[0])], angles, atol=1e-9)


def test_many_bones_in_one_call_are_each_bone_alone_and_scales_and_turns_follow_the_bases(rng):
    F = 30
    R = np.array([[random_rotation(rng) for _ in range(3)] for _ in range(F)])  # (F, 3 bones, 3, 3)
    scale = np.array([(0.5, 2.0, 1.5), (1.0, 1.0, 1.0), (-0.7, -0.7, -0.7)])
    basis = np.tile(np.eye(4), (F, 3, 1, 1))
    basis[:, :, :3, :3] = R * scale[None, :, None, :]
    previous = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])
    together = pk.rotation_channels(basis, [0, 1, 2], 'QUATERNION', previous)
    # read in place only when numpy's layout allows: a Fortran-ordered copy gives the same values
    np.testing.assert_array_equal(pk.rotation_channels(np.asfortranarray(basis), [0, 1, 2], 'QUATERNION', previous),
                                  together)
    for b in range(3):
        np.testing.assert_array_equal(together[:, b], channel_values(basis[:, b], 'QUATERNION', previous[b]))
    np.testing.assert_array_equal(pk.rotation_channels(basis, [2, 0], 'ZXY')[:, 0], channel_values(basis[:, 2], 'ZXY'))
    # Euler angles unwrapped bone by bone: three bones spun past pi about different axes, each from its own
    # previous values, give in one call what each gives alone.
    spun = np.tile(np.eye(4), (F, 3, 1, 1))
    for b, axis in enumerate(np.eye(3)):
        spun[:, b, :3, :3] = [rot(axis, a) @ R[0, b] for a in np.linspace(0.0, (3 + b) * np.pi, F)]
    start = np.array([[0.1, 0.2, 0.3], [7.0, -7.0, 0.0], [0.0, 0.0, -13.0]])
    for order in ('XYZ', 'ZXY'):
        one_call = pk.rotation_channels(spun, [0, 1, 2], order, start)
        for b in range(3):
            np.testing.assert_array_equal(one_call[:, b], pk.rotation_channels(spun, [b], order, start[b:b + 1])[:, 0])
        assert np.abs(np.diff(one_call, axis=0)).max() <= np.pi  # unwrapped: no step of 2 pi
    np.testing.assert_allclose(pk.basis_scales(basis, [0, 2]), np.broadcast_to(scale[[0, 2]], (F, 2, 3)), atol=1e-12)
    turns = pk.frame_turns(basis, [1])[:, 0]
    # the angle of R_f^T R_f+1 from its quaternion's w, as the bones are unscaled here
    relative = bases([R[f, 1].T @ R[f + 1, 1] for f in range(F - 1)])
    want = 2 * np.arccos(np.minimum(1.0, np.abs(channel_values(relative, 'QUATERNION')[:, 0])))
    np.testing.assert_allclose(turns, want, atol=1e-7)


@pytest.mark.parametrize("call, match", [
    (lambda b: pk.rotation_channels(b, [0], 'EULER'), "mode must be"),
    (lambda b: pk.rotation_channels(b, [3], 'XYZ'), "bones: 3 is out of range"),
    (lambda b: pk.rotation_channels(b, ["hand"], 'XYZ'), "bones must hold bone indices"),
    (lambda b: pk.frame_turns(b, 1), "bones must be a sequence"),
    (lambda b: pk.rotation_channels(b, [0], 'XYZ', np.zeros((1, 4))), r"previous must have shape \(1, 3\)"),
    (lambda b: pk.rotation_channels(b[0], [0], 'XYZ'), r"basis must have shape \(frames, bones, 4, 4\)"),
    (lambda b: pk.basis_scales(np.where(np.isnan(b), 0, np.nan), [0]), r"basis\[0, 0\] is not finite"),
    (lambda b: pk.frame_turns(b[:0], [0]), "basis holds no frames"),
])
def test_bad_input_names_the_argument(call, match):
    basis = np.tile(np.eye(4), (5, 2, 1, 1))
    with pytest.raises(ValueError, match=match):
        call(basis)


def test_degenerate_and_sheared_bases_give_finite_values():
    """The core never returns NaN: a zero scale, a flattened or a sheared basis still give finite keys."""
    zero = np.eye(4)
    zero[:3, 0] = 0.0  # X scaled to 0
    flat = np.diag([1.0, 0.0, 0.0, 1.0])
    shear = np.eye(4)
    shear[0, 1] = 5.0
    basis = np.stack([zero, flat, shear, -np.eye(4) + 2 * np.diag([0, 0, 0, 1.0])])[:, None]  # (4 frames, 1 bone)
    for mode in ['QUATERNION', 'AXIS_ANGLE', *rk.EULER_ORDERS]:
        assert np.isfinite(pk.rotation_channels(basis, None, mode)).all(), mode
    assert np.isfinite(pk.basis_scales(basis)).all() and np.isfinite(pk.frame_turns(basis)).all()
