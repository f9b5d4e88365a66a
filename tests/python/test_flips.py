"""addon/flips.py without Blender: a bone that turns a lot while its goal hardly moves is a pop."""
import importlib.util
import pathlib

import numpy as np
import pinvik_core as pk
import pytest

from conftest import chain_rig, random_rotation, rot

_spec = importlib.util.spec_from_file_location("flips", pathlib.Path(__file__).resolve().parents[2] / "addon" / "flips.py")
flips = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(flips)


def motion(angles, scale=1.0):
    """(F, 2, 4, 4): bone 0 turning about X by `angles`, bone 1 still; bone 0 scaled by `scale`."""
    basis = np.tile(np.eye(4), (len(angles), 2, 1, 1))
    for f, a in enumerate(angles):
        basis[f, 0, :3, :3] = rot([1, 0, 0], a) * scale
    return basis


def test_a_jump_with_a_still_goal_is_a_pop_and_a_jump_with_a_moving_goal_is_not():
    frames = np.arange(1.0, 11.0)
    angles = 0.02 * np.arange(10)
    angles[6:] += 2.0  # the elbow flips between frames 6 and 7
    basis = motion(angles, scale=1.7)  # scale must not read as a turn
    lengths = np.array([1.0, 1.0])
    chains = [[0, 1]]
    still = np.zeros((10, 1, 3)) + 0.001 * np.arange(10)[:, None, None]
    assert flips.find(frames, pk.frame_turns(basis, [0, 1]), [0, 1], ["elbow", "hand"], chains, lengths, still) == {"elbow": [7.0]}
    jumping = still.copy()
    jumping[6:] += [0.5, 0, 0]  # the goal jumped a quarter of the chain: the turn follows it
    assert flips.find(frames, pk.frame_turns(basis, [0, 1]), [0, 1], ["elbow", "hand"], chains, lengths, jumping) == {}
    smooth = motion(0.4 * np.arange(10))  # fast but under the threshold: not a pop
    assert flips.find(frames, pk.frame_turns(smooth, [0]), [0], ["elbow", "hand"], chains, lengths, still) == {}
    assert flips.find(frames[:1], pk.frame_turns(basis[:1], [0]), [0], ["elbow", "hand"], chains, lengths, still[:1]) == {}


def test_the_anchor_of_a_bone_is_what_the_highest_chain_holding_it_hangs_from():
    parents = [-1, 0, 1, 2, 3, 2]  # 0 root, 1 spine, 2 chest, 3 upper arm, 4 forearm; 5 neck on the chest
    assert flips.anchors(parents, [[4, 3]]) == {4: 2, 3: 2}
    assert flips.anchors(parents, [[4, 3], [4, 3, 2, 1]]) == {4: 0, 3: 0, 2: 0, 1: 0}
    assert flips.anchors(parents, [[4, 3, 2, 1], [4, 3]]) == {4: 0, 3: 0, 2: 0, 1: 0}  # in either order
    deep = [-1] + list(range(5000))  # deeper than Python's recursion limit
    assert flips.anchors(deep, [[5000, 4999]]) == {5000: 4998, 4999: 4998}
    assert flips.anchors(parents, [[5, 2, 1, 0], [4, 3]]) == {5: -1, 2: -1, 1: -1, 0: -1, 4: 2, 3: 2}


def test_a_straight_limb_that_must_bend_is_not_a_pop_but_an_elbow_that_flips_is():
    """A goal 4% of the chain's length nearer than full reach bends a straight limb by about 0.57 rad at
    the joint (over ANGLE in the lower bone's own basis), while each bone turns by half that in the
    limb's space; an elbow flipping sides turns the upper bone by the whole bend there."""
    rest = np.tile(np.eye(4), (3, 1, 1))
    rest[:, 1, 3] = [0.0, 1.0, 2.0]  # a root, then the limb's two bones along Y, each 1 long
    skel = pk.Skeleton([-1, 0, 1], rest, [1.0, 1.0, 1.0])
    phi = np.arccos(0.96)  # each bone's angle from the line to the goal once the goal is 4% nearer
    basis = np.tile(np.eye(4), (3, 3, 1, 1))
    basis[1, 1, :3, :3] = rot([1, 0, 0], phi)
    basis[1, 2, :3, :3] = rot([1, 0, 0], -2 * phi)
    basis[2, 1, :3, :3] = rot([1, 0, 0], -phi)  # and then the elbow flips to the other side
    basis[2, 2, :3, :3] = rot([1, 0, 0], 2 * phi)
    chains = [[2, 1]]
    lengths = np.ones(3)
    poses = skel.fk(basis)
    tip = poses[:, 2, :3, 3] + poses[:, 2, :3, 1]
    assert np.linalg.norm(tip[1] - tip[2]) < 1e-12  # the flip leaves the hand where it was
    goals = tip[:, None, :]
    frames = np.array([1.0, 2.0, 3.0])
    local = pk.frame_turns(basis, [1, 2])
    assert local[0, 1] > flips.ANGLE  # in its own basis, the lower bone's bend reads as a pop
    anchor_of = flips.anchors(skel.parents, chains)
    turns = pk.frame_turns(flips.in_anchor_space(poses, [1, 2], anchor_of))
    assert turns[0].max() < flips.ANGLE and turns[1, 0] > flips.ANGLE
    assert flips.find(frames, turns, [1, 2], ["root", "upper", "lower"], chains, lengths, goals) == {
        "upper": [3.0], "lower": [3.0]}


def test_the_native_anchored_turns_match_the_poses_taken_to_the_anchor_and_refuse_bad_input(rng):
    skel = pk.Skeleton(*chain_rig(n=5))
    basis = np.tile(np.eye(4), (6, 5, 1, 1))
    for f in range(6):
        for b in range(5):
            basis[f, b, :3, :3] = random_rotation(rng) * [1.0 + 0.5 * b, 1.0, 0.6]  # scales are not turns
    bones, anchors = [4, 3, 2], [1, 1, -1]
    native = skel.frame_turns(basis, bones, anchors)
    taken = flips.in_anchor_space(skel.fk(basis), bones, dict(zip(bones, anchors)))
    assert native.shape == (5, 3) and np.allclose(native, pk.frame_turns(taken), atol=1e-12)
    assert skel.frame_turns(basis[:1], bones, anchors).shape == (0, 3)
    with pytest.raises(ValueError, match=r"bones\[1\] = 7"):
        skel.frame_turns(basis, [4, 7], [1, 1])
    with pytest.raises(ValueError, match=r"anchors\[0\] = -2"):
        skel.frame_turns(basis, [4], [-2])
    with pytest.raises(ValueError, match="one bone"):
        skel.frame_turns(basis, [4, 3], [1])
    with pytest.raises(ValueError, match="basis"):
        skel.frame_turns(basis[:, :4], bones, anchors)
    # Rotations times uniform scales, rounded to float32 as Blender's data: the native count takes their
    # columns over their lengths, the numpy one the nearest rotation; they agree to float32 precision.
    uniform = np.tile(np.eye(4), (6, 5, 1, 1))
    for f in range(6):
        for b in range(5):
            uniform[f, b, :3, :3] = random_rotation(rng) * (0.5 + 0.3 * b)
    uniform = uniform.astype(np.float32).astype(np.float64)
    native = skel.frame_turns(uniform, bones, anchors)
    taken = flips.in_anchor_space(skel.fk(uniform), bones, dict(zip(bones, anchors)))
    assert np.allclose(native, pk.frame_turns(taken), atol=1e-5)
    bad = basis.copy()
    bad[3, 2, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"basis\[3, 2\]"):
        skel.frame_turns(bad, bones, anchors)
