"""The bad-input matrix: every case a fault sweep found, through api.solve and api.bake. Each one is
refused with a message that names the thing, and the file is left exactly as it was (poses, keys,
actions, constraints), or, where the input is merely degenerate, solved without a crash."""
import bpy
import numpy as np
import pytest

import pinvik
import rigs
from pinvik.errors import PinvikError
from test_bake import animated_goal
from test_solve import add_target


def file_state():
    """Everything a refused call must leave alone, as plain values."""
    state = {}
    for o in bpy.data.objects:
        entry = {"matrix": [tuple(r) for r in o.matrix_basis], "constraints": [(c.name, c.mute) for c in o.constraints]}
        if o.type == 'ARMATURE':
            entry["pose"] = [(pb.rotation_mode, tuple(pb.rotation_quaternion), tuple(pb.rotation_euler),
                              tuple(pb.rotation_axis_angle), tuple(pb.location), tuple(pb.scale),
                              [(c.name, c.mute) for c in pb.constraints]) for pb in o.pose.bones]
        ad = o.animation_data
        if ad is not None:
            entry["action"] = ad.action.name if ad.action else None
            entry["tweak"] = ad.use_tweak_mode
            if pinvik.compat.SLOTTED:
                entry["slot"] = ad.action_slot.identifier if ad.action_slot else None
        state[o.name] = entry
    for a in bpy.data.actions:
        curves = []
        for o in bpy.data.objects:
            if o.animation_data is not None and o.animation_data.action == a:
                curves = sorted((fc.data_path, fc.array_index, tuple(tuple(k.co) for k in fc.keyframe_points),
                                 len(fc.sampled_points)) for fc in pinvik.keyframes.object_fcurves(o, a))
        state["action " + a.name] = (a.use_fake_user, a.users, curves)
    return state


def arm_with_goal(n=3, keyed=True):
    """A keyed chain with a target on its tip towards an animated goal."""
    obj = rigs.chain("Arm", n=n)
    if keyed:
        for f, angle in ((1, 0.0), (30, 0.4)):
            obj.pose.bones["B0"].rotation_quaternion = (np.cos(angle), np.sin(angle), 0, 0)
            obj.pose.bones["B0"].keyframe_insert("rotation_quaternion", frame=f)
    goal = animated_goal()
    add_target(obj, f"B{n - 1}", goal)
    bpy.context.scene.frame_set(1)  # every animated value as frame 1 evaluates it
    return obj, goal


def copy_rotation(obj, goal):
    c = obj.pose.bones["B1"].constraints.new('COPY_ROTATION')
    c.target = goal


def damped_track(obj, goal):
    c = obj.pose.bones["B1"].constraints.new('DAMPED_TRACK')
    c.target = goal


def rotation_driver(obj, goal):
    fc = obj.pose.bones["B1"].driver_add("rotation_quaternion", 1)
    fc.driver.expression = "0.3"


def another_ik(obj, goal):
    c = obj.pose.bones["B1"].constraints.new('IK')
    c.target, c.chain_count = rigs.empty("Other", (1, 1, 1)), 2


def goal_on_chain_root(obj, goal):
    goal.parent, goal.parent_type, goal.parent_bone = obj, 'BONE', "B0"


def goal_is_effector_bone(obj, goal):
    t = obj.pinvik.targets[0]
    t.goal, t.goal_bone = obj, "B2"


def goal_on_effector(obj, goal):
    goal.parent, goal.parent_type, goal.parent_bone = obj, 'BONE', "B2"


def goal_follows_chain_by_constraint(obj, goal):
    c = goal.constraints.new('CHILD_OF')
    c.target, c.subtarget = obj, "B1"


def zero_scale(obj, goal):
    obj.scale = (0, 0, 0)


def flat_scale(obj, goal):
    obj.scale = (1, 0, 1)


def nla_tweak(obj, goal):
    ad = obj.animation_data
    action = ad.action
    track = ad.nla_tracks.new()
    strip = track.strips.new("Strip", 11, action)
    ad.action = None
    strip.select = True
    ad.nla_tracks.active = track
    ad.use_tweak_mode = True


def samples(obj, goal):
    ad = obj.animation_data
    for fc in pinvik.keyframes.object_fcurves(obj, ad.action):
        if fc.array_index == 0:
            fc.convert_to_samples(1, 30)


REFUSED = [
    (copy_rotation, "Bone 'B1' of 'Arm' has the constraint 'Copy Rotation' (COPY_ROTATION)"),
    (damped_track, "Bone 'B1' of 'Arm' has the constraint 'Damped Track' (DAMPED_TRACK)"),
    (rotation_driver, "Bone 'B1' of 'Arm' has a driver on rotation_quaternion"),
    (another_ik, "Bone 'B0' of 'Arm' is in the chain of the active IK constraint 'IK' on 'B1'"),
    (goal_on_chain_root, "the goal 'Goal' follows the bone 'B0'"),
    (goal_is_effector_bone, "the goal 'Arm' bone 'B2' follows the bone 'B2'"),
    (goal_on_effector, "the goal 'Goal' follows the bone 'B2'"),
    (goal_follows_chain_by_constraint, "the goal 'Goal' follows the bone 'B1'"),
    (zero_scale, "Armature 'Arm' has a singular object transform"),
    (flat_scale, "Armature 'Arm' has a singular object transform"),
]
WRITES_ONLY = [  # refused where PinvIK would write keys
    (nla_tweak, "'Arm' is in NLA tweak mode"),
    (samples, 'the F-curve pose.bones["B0"].rotation_quaternion[0] of action'),
]


@pytest.mark.parametrize("call", ["solve", "bake", "bake_in_place"])
@pytest.mark.parametrize("setup, text", REFUSED + WRITES_ONLY, ids=lambda v: getattr(v, "__name__", ""))
def test_refused_by_name_and_nothing_changes(setup, text, call):
    obj, goal = arm_with_goal()
    setup(obj, goal)
    bpy.context.view_layer.update()
    if call == "solve" and (setup, text) in WRITES_ONLY:
        call = "solve_and_key"
    before = file_state()
    with pytest.raises(PinvikError, match=None) as err:
        if call == "solve":
            pinvik.api.solve(obj)
        elif call == "solve_and_key":
            pinvik.api.solve(obj, insert_keyframes=True)
        else:
            pinvik.api.bake(obj, 1, 21, new_action=call == "bake")
    assert text in str(err.value)
    assert file_state() == before


@pytest.mark.parametrize("setup", [s for s, _ in WRITES_ONLY], ids=lambda s: s.__name__)
def test_solving_without_keys_is_allowed_where_only_keys_are_refused(setup):
    obj, goal = arm_with_goal()
    setup(obj, goal)
    report = pinvik.api.solve(obj, insert_keyframes=False)
    assert report.converged


def test_a_write_that_fails_midway_puts_every_armature_back(monkeypatch):
    """All checks pass, then the second armature's write fails: the first armature's keys (written
    already) are undone too, for both a new action and keys replaced in place."""
    for new_action in (True, False):
        bpy.ops.wm.read_homefile(use_factory_startup=True)
        a, goal = arm_with_goal()
        b = rigs.chain("Other", n=3)
        for f in (1, 30):
            b.pose.bones["B1"].keyframe_insert("rotation_quaternion", frame=f)
        add_target(b, "B2", goal)
        before = file_state()
        real = pinvik.keyframes._replace_range
        calls = []

        def failing(fc, *args):
            calls.append(fc.id_data.name)
            if len(calls) > 4 and fc.id_data != a.animation_data.action:
                raise RuntimeError("disk full")
            return real(fc, *args)
        monkeypatch.setattr(pinvik.keyframes, "_replace_range", failing)
        with pytest.raises(RuntimeError, match="disk full"):
            pinvik.api.bake([a, b], 1, 21, new_action=new_action)
        monkeypatch.setattr(pinvik.keyframes, "_replace_range", real)
        assert len(set(calls)) == 2  # both armatures' actions were being written
        after = file_state()
        assert after == before, new_action


@pytest.mark.parametrize("value, name", [(float("nan"), "step"), (float("inf"), "step"), ("3", "step")])
def test_non_numeric_frames_name_the_argument(value, name):
    obj, _ = arm_with_goal()
    before = file_state()
    with pytest.raises(PinvikError, match=f"{name} must be a finite number of frames"):
        pinvik.api.bake(obj, 1, 3, value)
    with pytest.raises(PinvikError, match="frame_end must be a finite number of frames"):
        pinvik.api.bake(obj, 1, float("nan"))
    assert file_state() == before


@pytest.mark.parametrize("options", [{"warm_start": False}, "dls", 0])
def test_a_bake_refuses_options_that_are_not_options_before_it_reads_or_writes(options):
    obj, _ = arm_with_goal()
    before = file_state()
    with pytest.raises(PinvikError, match="options must be a pinvik_core.Options"):
        pinvik.api.bake(obj, 1, 3, options=options)
    assert file_state() == before


@pytest.mark.parametrize("method", ["pinv", "lm", "dls"])
@pytest.mark.parametrize("case", ["all_locked", "head_of_root", "locked_with_rest"])
def test_nothing_to_move_through_the_add_on_does_not_crash(method, case):
    """The fuzz sweep's segfault through ordinary settings: every chain bone IK-locked with Pseudo-Inverse
    or LM, Use Tail off with Chain Length 1 on the root, all locked with Rest Stiffness 0.5."""
    obj, goal = arm_with_goal(keyed=False)
    t = obj.pinvik.targets[0]
    obj.pinvik.method = method
    if case == "head_of_root":
        t.bone, t.use_tail, t.chain_count = "B0", False, 1
    else:
        for pb in obj.pose.bones:
            pb.lock_ik_x = pb.lock_ik_y = pb.lock_ik_z = True
    if case == "locked_with_rest":
        obj.pinvik.rest_weight = 0.5
    before = file_state()
    report = pinvik.api.solve(obj)
    assert not report.converged and report.bones == [] and np.isfinite(report.residuals).all()
    assert file_state() == before


@pytest.mark.parametrize("value", ["no", "False", 1])
def test_a_solve_refuses_insert_keyframes_that_is_not_a_bool_before_it_writes(value):
    """A string "no" is true in Python: taken as it is, the solve would key. It is refused by name,
    with the pose and the keys as they were."""
    obj, goal = arm_with_goal()
    bpy.context.view_layer.update()
    before = file_state()
    with pytest.raises(PinvikError, match="insert_keyframes must be True or False"):
        pinvik.api.solve(obj, insert_keyframes=value)
    assert file_state() == before
