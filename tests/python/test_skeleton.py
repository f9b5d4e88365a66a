"""Skeleton construction, IK settings and FK through the bindings."""
import numpy as np
import pinvik_core as pk
import pytest

from conftest import chain_rig, numpy_fk, random_rotation


def test_fk_matches_blender_formula(rng):
    parents, rest, lengths = chain_rig(6, seed=3)
    skel = pk.Skeleton(parents, rest, lengths)
    basis = np.tile(np.eye(4), (6, 1, 1))
    for b in basis:
        b[:3, :3] = random_rotation(rng) * rng.uniform(0.5, 2.0)
        b[:3, 3] = rng.normal(size=3)
    np.testing.assert_allclose(skel.fk(basis), numpy_fk(parents, rest, basis), atol=1e-12)
    assert skel.bone_count == 6
    assert skel.parents == list(parents)


def test_set_ik_round_trip():
    skel = pk.Skeleton(*chain_rig(3))
    skel.set_ik(1, lock=(True, False, False), use_limit=(False, True, True), min=(0, -1, -0.5),
                max=(0, 1, 0.5), stiffness=(0.1, 0.2, 0.3), stretch=0.25)
    ik = skel.get_ik(1)
    assert ik["lock"] == (True, False, False)
    assert ik["use_limit"] == (False, True, True)
    assert ik["min"] == (0, -1, -0.5) and ik["max"] == (0, 1, 0.5)
    assert ik["stiffness"] == pytest.approx((0.1, 0.2, 0.3))
    assert ik["stretch"] == 0.25
    assert skel.get_ik(0)["lock"] == (False, False, False)


@pytest.mark.parametrize("change, name", [
    (lambda p, r, l: (np.array([0, 0, 1]), r, l), "parents[0]"),
    (lambda p, r, l: (np.array([-1, 2, 1]), r, l), "parents[1]"),
    (lambda p, r, l: (p.astype(float), r, l), "parents"),
    (lambda p, r, l: (p, r[:2], l), "rest"),
    (lambda p, r, l: (p, r[:, :3, :3], l), "rest"),
    (lambda p, r, l: (p, r, l[:2]), "lengths"),
    (lambda p, r, l: (p, r, np.array([1.0, -1.0, 1.0])), "lengths[1]"),
    (lambda p, r, l: (p, np.where(np.eye(4, dtype=bool), np.nan, r), l), "rest[0]"),
])
def test_bad_skeleton_names_argument(change, name):
    parents, rest, lengths = chain_rig(3)
    with pytest.raises(ValueError, match=name.replace("[", r"\[").replace("]", r"\]")):
        pk.Skeleton(*change(parents, rest, lengths))


@pytest.mark.parametrize("kwargs, text", [
    (dict(bone=5), "bone 5"),
    (dict(bone=-1), "bone -1"),
    (dict(bone=0, use_limit=(True, False, False), min=(1, 0, 0), max=(-1, 0, 0)), "min x"),
    (dict(bone=0, stiffness=(0, 1.0, 0)), "stiffness y"),
    (dict(bone=0, stretch=2.0), "stretch"),
    (dict(bone=0, min=(0, 0)), "min"),
])
def test_bad_ik_settings_name_argument(kwargs, text):
    skel = pk.Skeleton(*chain_rig(3))
    with pytest.raises(ValueError, match=text):
        skel.set_ik(**kwargs)


def test_fk_rejects_wrong_shape_and_nan():
    skel = pk.Skeleton(*chain_rig(3))
    with pytest.raises(ValueError, match=r"basis must have shape \(3, 4, 4\)"):
        skel.fk(np.tile(np.eye(4), (2, 1, 1)))
    bad = np.tile(np.eye(4), (3, 1, 1))
    bad[2, 0, 3] = np.inf
    with pytest.raises(ValueError, match=r"basis\[2\]"):
        skel.fk(bad)


def test_swing_twist_reads_back_limits_angles():
    basis = np.tile(np.eye(4), (2, 1, 1))
    c, s = np.cos(0.3), np.sin(0.3)
    basis[0, :3, :3] = [[1, 0, 0], [0, c, -s], [0, s, c]]  # 0.3 rad about X: pure swing
    basis[1, :3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]  # 0.3 rad about Y: pure twist
    np.testing.assert_allclose(pk.swing_twist(basis), [[0.3, 0, 0], [0, 0.3, 0]], atol=1e-12)


def test_blender_float32_pi_limits_are_accepted_and_clamped():
    skel = pk.Skeleton(*chain_rig(2))
    pi32 = float(np.float32(np.pi))  # Blender's default ik_max, slightly above pi
    skel.set_ik(0, use_limit=(True, True, True), min=(-pi32,) * 3, max=(pi32,) * 3)
    ik = skel.get_ik(0)
    assert ik["min"] == (-np.pi,) * 3 and ik["max"] == (np.pi,) * 3
    with pytest.raises(ValueError, match="min/max x must lie in"):
        skel.set_ik(0, use_limit=(True, False, False), min=(-3.2, 0, 0), max=(0, 0, 0))


def test_fk_of_many_poses_equals_one_by_one(rng):
    parents, rest, lengths = chain_rig(5, seed=11)
    skel = pk.Skeleton(parents, rest, lengths)
    basis = np.tile(np.eye(4), (7, 5, 1, 1))
    for b in basis.reshape(-1, 4, 4):
        b[:3, :3] = random_rotation(rng)
    many = skel.fk(basis)
    assert many.shape == (7, 5, 4, 4)
    for f in range(7):
        np.testing.assert_array_equal(many[f], skel.fk(basis[f]))
    with pytest.raises(ValueError, match=r"basis must have shape \(n, 4, 4\) or \(frames, 5, 4, 4\)"):
        skel.fk(basis[:, :3])
    basis[3, 2, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"basis\[2\]"):
        skel.fk(basis)


MODES = ["FULL", "FIX_SHEAR", "ALIGNED", "AVERAGE", "NONE", "NONE_LEGACY"]


def test_inheritance_round_trip_and_basis_from_pose_undoes_fk(rng):
    skel = pk.Skeleton(*chain_rig(7, seed=5))
    for b in range(1, 7):
        skel.set_inheritance(b, inherit_rotation=b != 3, inherit_scale=MODES[b % 6], local_location=b != 5)
    assert skel.get_inheritance(3) == {"inherit_rotation": False, "inherit_scale": "AVERAGE", "local_location": True}
    basis = np.tile(np.eye(4), (2, 7, 1, 1))
    for f in range(2):
        for b in range(7):
            basis[f, b, :3, :3] = random_rotation(rng) * rng.uniform(0.6, 1.6, 3)  # uneven scales too
            basis[f, b, :3, 3] = rng.normal(size=3) * 0.2
    pose = skel.fk(basis)
    assert not np.allclose(pose[0], numpy_fk(*chain_rig(7, seed=5)[:2], basis[0]), atol=1e-6)  # modes matter
    np.testing.assert_allclose(skel.basis_from_pose(pose, range(7)), basis, atol=1e-9)
    np.testing.assert_allclose(skel.basis_from_pose(pose[0], [2, 4]), basis[0, [2, 4]], atol=1e-9)


@pytest.mark.parametrize("call, text", [
    (lambda s: s.set_inheritance(1, inherit_scale="HALF"), "inherit_scale must be one of"),
    (lambda s: s.set_inheritance(3), "bone 3 is out of range"),
    (lambda s: s.get_inheritance(-1), "bone -1 is out of range"),
    (lambda s: s.basis_from_pose(np.tile(np.eye(4), (2, 1, 1)), [0]), "pose"),
    (lambda s: s.basis_from_pose(np.tile(np.eye(4), (3, 1, 1)), [3]), "bone 3 is out of range"),
    (lambda s: s.basis_from_pose(np.full((3, 4, 4), np.nan), [0]), "pose"),
    (lambda s: s.basis_from_pose(np.zeros((3, 4, 4)) + np.eye(4) * [0, 0, 0, 1], [1]), "singular frame"),
])
def test_bad_inheritance_and_pose_input_names_the_argument(call, text):
    skel = pk.Skeleton(*chain_rig(3))
    with pytest.raises(ValueError, match=text):
        call(skel)
