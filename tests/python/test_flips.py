"""addon/flips.py without Blender: a bone that turns a lot while its goal hardly moves is a pop."""
import importlib.util
import pathlib

import numpy as np
import pinvik_core as pk

from conftest import rot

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
