"""addon/rig_model.py without Blender: the bone subset a bake solves, and the basis that holds a sampled pose."""
import importlib
import pathlib
import sys
import types

import numpy as np

from conftest import numpy_fk, random_rotation

# The add-on's bpy-free modules, imported as a package without running its __init__ (which needs bpy).
_pkg = types.ModuleType("pinvik_nobpy")
_pkg.__path__ = [str(pathlib.Path(__file__).resolve().parents[2] / "addon")]
sys.modules.setdefault("pinvik_nobpy", _pkg)
rig_model = importlib.import_module("pinvik_nobpy.rig_model")


def tree_rig(rng):
    """root -> spine -> (arm -> hand, head), root -> leg -> foot: 7 bones, parents first."""
    parents = np.array([-1, 0, 1, 2, 1, 0, 5])
    rest = np.tile(np.eye(4), (7, 1, 1))
    for i in range(7):
        rest[i, :3, :3] = random_rotation(rng)
        rest[i, :3, 3] = rng.normal(size=3)
    basis = np.tile(np.eye(4), (7, 1, 1))
    for b in basis:
        b[:3, :3] = random_rotation(rng) * rng.uniform(0.8, 1.2)
        b[:3, 3] = rng.normal(size=3) * 0.1
    return rig_model.Rig(names=["root", "spine", "arm", "hand", "head", "leg", "foot"], parents=parents, rest=rest,
                         lengths=np.ones(7), basis=basis, ik={"ik_stretch": np.arange(7.0)})


def test_subset_keeps_the_ancestors_in_order_and_their_poses(rng):
    rig = tree_rig(rng)
    sub = rig.subset([3, 4])  # hand and head
    assert sub.names == ["root", "spine", "arm", "hand", "head"]
    assert sub.parents.tolist() == [-1, 0, 1, 2, 1]
    np.testing.assert_array_equal(sub.ik["ik_stretch"], [0, 1, 2, 3, 4])
    full_pose = numpy_fk(rig.parents, rig.rest, rig.basis)
    np.testing.assert_array_equal(numpy_fk(sub.parents, sub.rest, sub.basis), full_pose[:5])
    leg = rig.subset([5])
    assert leg.names == ["root", "leg"] and leg.parents.tolist() == [-1, 0] and leg.source == [0, 5]
    head = rig.subset([4])
    assert head.names == ["root", "spine", "head"] and head.parents.tolist() == [-1, 0, 1]
    np.testing.assert_array_equal(numpy_fk(head.parents, head.rest, head.basis), full_pose[[0, 1, 4]])
    foot = rig.subset([6])  # the dropped bones lie between: parents and settings must be re-indexed
    assert foot.parents.tolist() == [-1, 0, 1] and foot.source == [0, 5, 6]
    np.testing.assert_array_equal(foot.ik["ik_stretch"], [0, 5, 6])
    np.testing.assert_array_equal(numpy_fk(foot.parents, foot.rest, foot.basis), full_pose[[0, 5, 6]])


def test_basis_from_pose_gives_back_the_pose_under_fk(rng):
    rig = tree_rig(rng)
    frames = 4
    pose = np.stack([numpy_fk(rig.parents, rig.rest, rig.basis) for _ in range(frames)])
    for f in range(frames):  # what a constraint might do: move the spine and head anywhere
        for b in (1, 4):
            move = np.eye(4)
            move[:3, :3], move[:3, 3] = random_rotation(rng), rng.normal(size=3)
            pose[f, b] = move @ pose[f, b]
    still = [0, 1, 4]
    held = rig_model.basis_from_pose(rig, pose, still)
    for f in range(frames):
        basis = rig.basis.copy()
        basis[still] = held[f]
        got = numpy_fk(rig.parents, rig.rest, basis)
        np.testing.assert_allclose(got[still], pose[f, still], atol=1e-12)
    np.testing.assert_allclose(held[:, 0], np.broadcast_to(rig.basis[0], (frames, 4, 4)), atol=1e-12)
