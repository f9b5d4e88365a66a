"""addon/drag_chains.py without Blender: which bones a drag and its pins may turn."""
import importlib
import pathlib
import sys
import types

import pytest

_pkg = types.ModuleType("pinvik_nobpy")
_pkg.__path__ = [str(pathlib.Path(__file__).resolve().parents[2] / "addon")]
sys.modules.setdefault("pinvik_nobpy", _pkg)
drag_chains = importlib.import_module("pinvik_nobpy.drag_chains").drag_chains

# 0 hips -> 1 spine -> 2 chest -> (3 arm.L -> 4 hand.L), (5 arm.R -> 6 hand.R); 0 -> 7 thigh -> 8 foot
PARENTS = [-1, 0, 1, 2, 3, 2, 5, 0, 7]


def test_the_dragged_chain_runs_to_the_root_or_to_the_length_asked():
    c = drag_chains(PARENTS, 4, True, 0, [], set())
    assert c.dragged == [4, 3, 2, 1, 0] and c.longest == 5 and c.stopped_by == -1
    assert drag_chains(PARENTS, 4, True, 2, [], set()).dragged == [4, 3]
    assert drag_chains(PARENTS, 4, True, 99, [], set()).dragged == [4, 3, 2, 1, 0]


def test_the_head_moves_with_the_parents_only():
    assert drag_chains(PARENTS, 4, False, 2, [], set()).dragged == [3, 2]
    with pytest.raises(ValueError, match="no parent"):
        drag_chains(PARENTS, 0, False, 0, [], set())


def test_a_bone_that_may_not_move_ends_the_chain_and_rigid_ones_do_not_end_it():
    c = drag_chains(PARENTS, 4, True, 0, [], {1})
    assert c.dragged == [4, 3, 2] and c.longest == 3 and c.stopped_by == 1
    c = drag_chains(PARENTS, 4, True, 0, [], set(), rigid={3})
    assert c.dragged == [4, 3, 2, 1, 0]  # passes through the rigid arm
    c = drag_chains(PARENTS, 4, True, 0, [], {1}, rigid={2})
    assert c.dragged == [4, 3] and c.stopped_by == 2  # a rigid bone at the top adds nothing
    with pytest.raises(ValueError, match="nothing above it can move"):
        drag_chains(PARENTS, 4, True, 0, [], {4})


def test_pins_take_part_only_when_the_drag_moves_them_and_reach_up_to_its_top():
    c = drag_chains(PARENTS, 4, True, 0, [6, 8], set())
    assert c.pins == {6: [6, 5, 2, 1, 0], 8: [8, 7, 0]}
    c = drag_chains(PARENTS, 4, True, 3, [6, 8], set())  # top: the chest; the leg does not move
    assert c.pins == {6: [6, 5, 2]}
    c = drag_chains(PARENTS, 4, True, 2, [6, 8], set())  # only the arm moves: no pin is affected
    assert c.pins == {}
    assert drag_chains(PARENTS, 4, True, 0, [4], set()).pins == {}  # the dragged bone's own pin
    assert drag_chains(PARENTS, 4, False, 0, [4], set()).pins == {4: [4, 3, 2, 1, 0]}  # head: its tail holds


def test_a_pin_cut_off_from_the_drag_by_a_bone_that_may_not_move_is_unheld():
    c = drag_chains(PARENTS, 4, True, 0, [6], {5})
    assert c.pins == {} and c.unheld == {6: 5}
