"""Live posing without a window: pinvik.api.drag and the DragSession the drag operator's mouse moves run.
Everything is checked as Blender evaluates it: pins hold, limits and locks hold, Esc puts the pose back
bit for bit, the keys replay the pose the drag left, and bad input changes nothing."""
import os
import tempfile

import bpy
import numpy as np
import pinvik_core as pk
import pytest
from mathutils import Matrix, Vector

import pinvik
import rigs
from pinvik.drag import DragSession
from pinvik.errors import PinvikError

PINS = ("foot.L", "foot.R", "hand.R")


def tail_world(obj, bone):
    bpy.context.view_layer.update()
    return rigs.f64(obj.matrix_world @ obj.pose.bones[bone].tail)


def channels(obj):
    """Every pose channel as stored (single precision values, read exactly)."""
    return [(pb.rotation_mode, tuple(pb.rotation_quaternion), tuple(pb.rotation_euler),
             tuple(pb.rotation_axis_angle), tuple(pb.location), tuple(pb.scale)) for pb in obj.pose.bones]


def moved(obj, point, offset):
    """`point` moved by `offset` given in the armature's axes (the object is turned)."""
    return point + rigs.f64(obj.matrix_world.to_3x3()) @ np.array(offset, dtype=np.float64)


def pinned_metarig():
    obj = rigs.metarig()
    obj.location, obj.rotation_euler = (0.4, -0.2, 0.1), (0.0, 0.0, 0.5)  # world space is not armature space
    for name in PINS:
        pinvik.api.pin(obj, name)
    return obj


def test_a_drag_reaches_the_point_and_every_pin_holds():
    obj = pinned_metarig()
    before = {n: tail_world(obj, n) for n in PINS + ("hand.L",)}
    goal = moved(obj, before["hand.L"], [0.08, -0.12, 0.1])
    report = pinvik.api.drag(obj, "hand.L", goal)
    assert report.converged and report.residual <= 1e-5
    assert np.linalg.norm(tail_world(obj, "hand.L") - goal) <= 1e-5
    for name in PINS:  # as Blender shows them
        assert np.linalg.norm(tail_world(obj, name) - before[name]) <= 1e-5, name
        assert report.pins[name] <= 1e-5
    # The spine turned (the hand's chain runs to the root) and the pinned limbs made up for it.
    assert {"spine", "thigh.L", "upper_arm.R"} <= set(report.bones)
    assert report.chain[0] == "hand.L" and report.chain[-1] == "spine"


def test_out_of_reach_the_pins_still_hold_and_the_bone_gets_nearer():
    obj = pinned_metarig()
    before = {n: tail_world(obj, n) for n in PINS + ("hand.L",)}
    goal = moved(obj, before["hand.L"], [0.3, -0.3, 0.2])  # with the right arm nearly straight: too far
    report = pinvik.api.drag(obj, "hand.L", goal)
    assert not report.converged
    shown = np.linalg.norm(tail_world(obj, "hand.L") - goal)
    assert shown == pytest.approx(report.residual, abs=1e-5) and shown < 0.5 * np.linalg.norm(goal - before["hand.L"])
    for name in PINS:
        assert np.linalg.norm(tail_world(obj, name) - before[name]) <= 1e-5, name


def test_mouse_moves_follow_a_path_continuously_and_cancel_restores_every_channel_bit_for_bit():
    obj = pinned_metarig()
    for name, mode in (("forearm.L", 'XZY'), ("upper_arm.L", 'AXIS_ANGLE'), ("spine.001", 'YXZ')):
        obj.pose.bones[name].rotation_mode = mode
    rigs.random_pose(obj, np.random.default_rng(5), angle=0.15)
    before = channels(obj)
    pins_before = {n: tail_world(obj, n) for n in PINS}
    session = DragSession(obj, "hand.L")
    start = rigs.f64(session.grabbed)
    assert np.linalg.norm(start - tail_world(obj, "hand.L")) <= 1e-6
    turns = []
    for k in range(1, 41):  # a small circle, as a mouse drag makes it
        a = 2 * np.pi * k / 40
        report = session.step(start + 0.1 * np.array([np.sin(a), 0.0, 1.0 - np.cos(a)]))
        assert report.converged, k
        turns.append(obj.pose.bones["forearm.L"].matrix_basis.to_quaternion())
    for name in PINS:
        assert np.linalg.norm(tail_world(obj, name) - pins_before[name]) <= 1e-5
    steps = [a.rotation_difference(b).angle for a, b in zip(turns, turns[1:])]
    assert max(steps) < 0.2  # no pop between two mouse moves 1.6 cm apart
    session.cancel()
    assert channels(obj) == before


def test_ik_limits_and_locks_hold_on_every_step():
    obj = pinned_metarig()
    forearm, upper = obj.pose.bones["forearm.L"], obj.pose.bones["upper_arm.L"]
    forearm.lock_ik_y = forearm.lock_ik_z = True
    forearm.use_ik_limit_x, forearm.ik_min_x, forearm.ik_max_x = True, -0.1, 1.2
    upper.lock_ik_y = True
    session = DragSession(obj, "hand.L")
    start = rigs.f64(session.grabbed)
    for k in range(12):
        session.step(start + np.array([0.05 * k, -0.4, 0.02 * k]))
        bpy.context.view_layer.update()
        angles = pk.swing_twist(np.array([rigs.f64(forearm.matrix_basis), rigs.f64(upper.matrix_basis)]))
        assert -0.1 - 1e-6 <= angles[0, 0] <= 1.2 + 1e-6
        assert abs(angles[0, 1]) <= 1e-6 and abs(angles[0, 2]) <= 1e-6 and abs(angles[1, 1]) <= 1e-6
    session.cancel()


@pytest.mark.parametrize("mode, start, locks", [
    ('XYZ', (0.3, 0.2, 0.0), (True, True, False)),   # a hinge about Z, locked away from 0: solved in rounds
    ('ZXY', (0.0, 0.25, 0.4), (False, True, True)),  # a hinge about X
    ('XYZ', (0.0, 0.1, 0.2), (True, False, False)),  # X applied first, at 0: swing about Z and twist
    ('XYZ', (0.1, 0.1, 0.0), (False, False, True)),  # no turn keeps Z: held rigidly
    ('QUATERNION', None, (True, False, False)),      # a quaternion lock: held rigidly
], ids=["hinge-z-off-zero", "hinge-x", "x-locked", "z-locked", "quaternion"])
def test_transform_locks_hold_bit_for_bit_and_the_report_tells_what_blender_shows(mode, start, locks):
    obj = rigs.chain(n=3)
    pb = obj.pose.bones["B1"]
    pb.rotation_mode = mode
    if start is not None:
        pb.rotation_euler = start
    pb.lock_rotation = locks
    kept = [(tuple(pb.rotation_euler), tuple(pb.rotation_quaternion))]
    goal = tail_world(obj, "B2") + np.array([0.4, 0.5, -0.3])
    report = pinvik.api.drag(obj, "B2", goal)
    values = pb.rotation_euler if mode != 'QUATERNION' else pb.rotation_quaternion
    for axis, locked in enumerate(locks):
        if locked:
            before = kept[0][0] if mode != 'QUATERNION' else kept[0][1]
            assert values[axis + (mode == 'QUATERNION')] == before[axis + (mode == 'QUATERNION')], axis
    shown = np.linalg.norm(tail_world(obj, "B2") - goal)
    assert shown == pytest.approx(report.residual, abs=1e-6)
    assert report.converged and shown <= 1e-5  # the other bones reach it
    assert ("B1" in report.bones) == (mode == 'XYZ' and locks != (False, False, True) or mode == 'ZXY')


@pytest.mark.parametrize("seed", range(6))
def test_rounds_of_solve_and_lock_never_leave_the_point_farther_than_one_round(seed, monkeypatch):
    """Hinges about every axis, locked angles at 0 or not, a point in or out of reach: the rounds keep
    the best one's pose, so the point is never farther than after the first round (a later round that
    did worse once stayed written: 1.42 against 0.065 on one such rig), and the locks hold."""
    from pinvik import drag as drag_module
    rng = np.random.default_rng(seed)
    layout = [(str(rng.choice(['XYZ', 'ZXY', 'YZX'])), rng.uniform(-0.8, 0.8, 3) * (seed % 2), int(rng.integers(3)))
              for _ in range(3)]
    offset = rng.normal(scale=0.8, size=3)
    shown = []
    for rounds in (0, drag_module.LOCK_ROUNDS):
        monkeypatch.setattr(drag_module, "LOCK_ROUNDS", rounds)
        obj = rigs.chain(name=f"Arm{rounds}", n=4)
        for pb, (mode, euler, free) in zip(obj.pose.bones, layout):
            pb.rotation_mode, pb.rotation_euler = mode, euler
            pb.lock_rotation = [axis != free for axis in range(3)]
        kept = [tuple(pb.rotation_euler) for pb in obj.pose.bones[:3]]
        goal = tail_world(obj, "B3") + offset
        report = pinvik.api.drag(obj, "B3", goal)
        shown.append(np.linalg.norm(tail_world(obj, "B3") - goal))
        assert shown[-1] == pytest.approx(report.residual, abs=1e-6)
        for pb, before, (_, _, free) in zip(obj.pose.bones, kept, layout):
            assert all(pb.rotation_euler[a] == before[a] for a in range(3) if a != free)
    assert shown[1] <= shown[0] + 1e-9


def test_the_best_round_is_kept_on_a_rig_where_a_later_one_did_worse():
    obj = rigs.chain(n=4)
    for name, mode, euler, locks in (('B0', 'XYZ', (0.0, -0.41, 0.0), (True, False, True)),
                                     ('B1', 'ZXY', (0.0, 0.43, 0.0), (True, False, True)),
                                     ('B2', 'YZX', (-0.22, 0.0, 0.0), (False, True, True))):
        pb = obj.pose.bones[name]
        pb.rotation_mode, pb.rotation_euler, pb.lock_rotation = mode, euler, locks
    goal = tail_world(obj, "B3") + np.array([0.98, 0.54, -0.27])
    report = pinvik.api.drag(obj, "B3", goal)
    assert np.linalg.norm(tail_world(obj, "B3") - goal) == pytest.approx(report.residual, abs=1e-6)
    assert report.residual < 0.07  # out of reach by 0.0651; the round that did worse left 1.42


@pytest.mark.parametrize("autokey", [True, False], ids=["auto-keying", "no-keys"])
def test_the_keys_a_drag_writes_play_back_the_pose_it_left(autokey):
    obj = pinned_metarig()
    obj.pose.bones["forearm.L"].rotation_mode = 'ZXY'
    scene = bpy.context.scene
    scene.tool_settings.use_keyframe_insert_auto = autokey
    scene.frame_set(12)
    goal = moved(obj, tail_world(obj, "hand.L"), [0.05, -0.1, 0.12])
    report = pinvik.api.drag(obj, "hand.L", goal)
    left = {n: tail_world(obj, n) for n in report.bones}
    ad = obj.animation_data
    if not autokey:
        assert ad is None or ad.action is None
        return
    keyed = {fc.data_path for fc in pinvik.keyframes.object_fcurves(obj, ad.action)}
    assert 'pose.bones["forearm.L"].rotation_euler' in keyed
    assert 'pose.bones["spine"].rotation_quaternion' in keyed
    scene.frame_set(30)
    rigs.random_pose(obj, np.random.default_rng(1))  # scrambled, as another frame's edit would
    scene.frame_set(12)
    for name, where in left.items():
        assert np.linalg.norm(tail_world(obj, name) - where) <= 1e-6, name


def test_a_chain_length_limits_what_turns():
    obj = pinned_metarig()
    goal = moved(obj, tail_world(obj, "hand.L"), [0.0, -0.1, 0.05])
    report = pinvik.api.drag(obj, "hand.L", goal, chain=2)
    assert report.chain == ["hand.L", "forearm.L"]
    assert set(report.bones) <= {"hand.L", "forearm.L"}


def test_dragging_the_head_moves_the_parents_only():
    obj = pinned_metarig()
    goal = moved(obj, rigs.f64(obj.matrix_world @ obj.pose.bones["hand.L"].head), [0.0, -0.08, 0.06])
    report = pinvik.api.drag(obj, "hand.L", goal, use_tail=False, chain=2)
    bpy.context.view_layer.update()
    assert np.linalg.norm(rigs.f64(obj.matrix_world @ obj.pose.bones["hand.L"].head) - goal) <= 1e-5
    assert report.chain == ["forearm.L", "upper_arm.L"] and "hand.L" not in report.bones


def test_bad_input_is_refused_by_name_and_nothing_changes():
    obj = pinned_metarig()
    loose = bpy.data.objects.new("Loose", bpy.data.armatures.new("Loose"))  # in no scene: no pose
    before = channels(obj)
    for call, words in ((lambda: pinvik.api.drag(obj, "no such bone", (0, 0, 0)), "no such bone"),
                        (lambda: pinvik.api.drag(obj, "hand.L", (0, float("nan"), 0)), "position"),
                        (lambda: pinvik.api.drag(obj, "hand.L", (0, 0)), "position"),
                        (lambda: pinvik.api.drag(obj, "spine", (0, 0, 0), use_tail=False), "spine"),
                        (lambda: pinvik.api.drag(obj, "hand.L", (0, 0, 0), chain=-1), "chain"),
                        (lambda: pinvik.api.drag(obj, "hand.L", (0, 0, 0), chain="2"), "chain"),
                        (lambda: pinvik.api.drag(obj, "hand.L", (0, 0, 0), chain=1.5), "chain"),
                        (lambda: pinvik.api.pin(obj, "nope"), "nope"),
                        (lambda: pinvik.api.drag(obj, "hand.L", "abc"), "position"),
                        (lambda: pinvik.api.drag(obj, "hand.L", {"x": 1}), "position"),
                        (lambda: pinvik.api.drag(obj, "hand.L", object()), "position"),
                        (lambda: pinvik.api.drag(obj, "hand.L", (0, 0, 0), use_tail="no"), "use_tail"),
                        (lambda: pinvik.api.drag(obj, "hand.L", (0, 0, 0), insert_keyframes="yes"), "insert_keyframes"),
                        (lambda: pinvik.api.pin(obj, "hand.L", state="False"), "state"),
                        (lambda: pinvik.api.pin(obj, "hand.L", rotation=None), "rotation"),
                        (lambda: pinvik.api.drag(loose, "B0", (0, 0, 0)), "'Loose'.*no pose"),
                        (lambda: pinvik.api.pin(loose, "B0"), "'Loose'.*no pose"),
                        (lambda: pinvik.api.drag(bpy.data.objects.new("E", None), "hand.L", (0, 0, 0)), "'E'")):
        with pytest.raises(PinvikError, match=words):
            call()
    assert channels(obj) == before


def test_a_bone_a_constraint_moves_ends_the_chain_and_a_pin_it_cuts_off_is_refused():
    obj = pinned_metarig()
    con = obj.pose.bones["spine.002"].constraints.new('COPY_ROTATION')
    con.target = rigs.empty("Turner", (0, 0, 0))
    goal = moved(obj, tail_world(obj, "hand.L"), [0.0, -0.05, 0.05])
    # hand.R's way to the dragged chain (which now stops at spine.003) is clear: it holds.
    report = pinvik.api.drag(obj, "hand.L", goal)
    assert report.chain[-1] == "spine.003" and "spine.002" not in report.bones
    # A pin below a moved bone that the drag cannot turn: refused, naming both.
    obj.pose.bones["forearm.R"].constraints.new('COPY_ROTATION').target = bpy.data.objects["Turner"]
    before = channels(obj)
    with pytest.raises(PinvikError, match=r"Pin 'hand.R'.*forearm.R"):
        pinvik.api.drag(obj, "hand.L", goal)
    assert channels(obj) == before


def test_what_blender_would_not_show_or_key_is_refused_by_name_and_nothing_changes():
    """A pin that a constraint ties to the dragged chain, a zero object scale, the Rest Position, and
    keys into a locked F-curve or a linked action: each refused before anything is written."""
    obj = rigs.chain(n=3)
    bpy.ops.object.mode_set(mode='EDIT')
    p = obj.data.edit_bones.new("P")
    p.head, p.tail = (1.0, 0.0, 0.0), (1.0, 0.0, 0.5)
    bpy.ops.object.mode_set(mode='POSE')
    con = obj.pose.bones["P"].constraints.new('COPY_LOCATION')
    con.target, con.subtarget, con.head_tail = obj, "B1", 1.0
    pinvik.api.pin(obj, "P")
    goal = tail_world(obj, "B2") + np.array([0.6, 0.4, -0.5])
    before = channels(obj)
    with pytest.raises(PinvikError, match=r"Pin 'P' cannot be held.*follow 'B1'"):
        pinvik.api.drag(obj, "B2", goal)
    pinvik.api.pin(obj, "P", state=False)
    obj.scale = (0.0, 1.0, 1.0)
    with pytest.raises(PinvikError, match="'Arm' has a singular object transform"):
        pinvik.api.drag(obj, "B2", goal)
    obj.scale = (1.0, 1.0, 1.0)
    obj.data.pose_position = 'REST'
    with pytest.raises(PinvikError, match="'Arm' shows its Rest Position"):
        pinvik.api.drag(obj, "B2", goal)
    obj.data.pose_position = 'POSE'
    assert channels(obj) == before

    pinvik.keyframes.key_rotations_now(obj, [obj.pose.bones["B1"]])
    curves = pinvik.keyframes.object_fcurves(obj, obj.animation_data.action)
    curves[0].lock = True
    keys = [tuple(k.co) for fc in curves for k in fc.keyframe_points]
    with pytest.raises(PinvikError, match=r'F-curve pose.bones\["B1"\].rotation_quaternion\[0\].*is locked'):
        pinvik.api.drag(obj, "B2", goal, insert_keyframes=True)
    assert channels(obj) == before and [tuple(k.co) for fc in curves for k in fc.keyframe_points] == keys

    path = os.path.join(tempfile.mkdtemp(prefix="pinvik-lib-"), "lib.blend")
    action = bpy.data.actions.new("Shared")
    action.use_fake_user = True
    bpy.data.libraries.write(path, {action})
    with bpy.data.libraries.load(path, link=True) as (src, dst):
        dst.actions = ["Shared"]
    obj.animation_data.action = dst.actions[0]
    with pytest.raises(PinvikError, match="'Arm': its action 'Shared' is linked"):
        pinvik.api.drag(obj, "B2", goal, insert_keyframes=True)
    assert channels(obj) == before


def test_pinning_selected_bones_keeps_the_rotation_pins_they_had():
    obj = rigs.chain(n=3)
    pinvik.api.pin(obj, "B1", rotation=True)
    for pb in obj.pose.bones:
        pinvik.compat.select_bone(obj, pb.name, pb.name in ("B1", "B2"))
    assert bpy.ops.pinvik.pin_toggle() == {'FINISHED'}
    assert {pb.name: (pb.pinvik_pin.pinned, pb.pinvik_pin.rotation) for pb in obj.pose.bones} == \
        {"B0": (False, False), "B1": (True, True), "B2": (True, False)}
    assert bpy.ops.pinvik.pin_toggle() == {'FINISHED'}  # all pinned now: unpins them
    assert not any(pb.pinvik_pin.pinned or pb.pinvik_pin.rotation for pb in obj.pose.bones)


def test_pins_are_stored_in_the_file_and_unpin_all_clears_them():
    obj = pinned_metarig()
    pinvik.api.pin(obj, "hand.R", rotation=True)
    path = os.path.join(tempfile.mkdtemp(prefix="pinvik-pins-"), "pins.blend")
    name = obj.name
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects[name]
    assert pinvik.pins.pinned(obj) == {"foot.L": False, "foot.R": False, "hand.R": True}
    assert pinvik.api.unpin_all(obj) == 3 and pinvik.pins.pinned(obj) == {}


def test_a_pinned_rotation_holds_too():
    obj = pinned_metarig()
    pinvik.api.pin(obj, "hand.R", rotation=True)
    bpy.context.view_layer.update()
    turn = rigs.f64((obj.matrix_world @ obj.pose.bones["hand.R"].matrix).to_3x3())
    goal = moved(obj, tail_world(obj, "hand.L"), [0.06, -0.1, 0.08])
    report = pinvik.api.drag(obj, "hand.L", goal)
    assert report.converged and report.pin_rotations["hand.R"] <= 1e-5
    bpy.context.view_layer.update()
    now = rigs.f64((obj.matrix_world @ obj.pose.bones["hand.R"].matrix).to_3x3())
    assert np.abs(now - turn).max() <= 2e-5


def test_the_fk_controls_of_a_generated_rigify_rig_drag_and_hold():
    rig = rigs.rigify_rig()
    bpy.ops.object.mode_set(mode='POSE')
    pinvik.api.pin(rig, "hand_fk.L")
    tip = tail_world(rig, "hand_fk.L")
    wrist = tail_world(rig, "forearm_fk.L")
    # The wrist swung 25 degrees about the pinned fingertip: a place the arm can take with the tip held.
    axis = Vector(np.cross(tip - wrist, (0.0, 0.0, 1.0))).normalized()
    goal = tip + rigs.f64(Matrix.Rotation(0.44, 3, axis) @ Vector(wrist - tip))
    report = pinvik.api.drag(rig, "forearm_fk.L", goal)
    # The chain stops below the mechanism bone whose constraints carry the arm (inheriting its scale
    # 'AVERAGE' and 'ALIGNED'); the pinned FK hand holds through its locked, scale-copying parent.
    assert report.chain == ["forearm_fk.L", "upper_arm_fk.L"]
    assert report.converged and np.linalg.norm(tail_world(rig, "forearm_fk.L") - goal) <= 1e-5
    assert np.linalg.norm(tail_world(rig, "hand_fk.L") - tip) <= 1e-5
    assert set(report.bones) == {"forearm_fk.L", "upper_arm_fk.L", "hand_fk.L"}
    # The FK hand itself drags the whole FK arm.
    pinvik.api.unpin_all(rig)
    goal = moved(rig, tail_world(rig, "hand_fk.L"), [-0.05, -0.1, 0.1])
    report = pinvik.api.drag(rig, "hand_fk.L", goal)
    assert report.chain == ["hand_fk.L", "MCH-hand_fk.L", "forearm_fk.L", "upper_arm_fk.L"]
    assert report.converged and np.linalg.norm(tail_world(rig, "hand_fk.L") - goal) <= 1e-5
    # A bone locked on every axis, under bones that constraints carry, dragged with a chain of 1: it
    # cannot turn, and the report says where Blender shows it (its pose was once taken from its channels
    # through the constrained bones above, off by 0.67).
    rig.pose.bones["chest"].rotation_mode = 'XYZ'
    rig.pose.bones["chest"].rotation_euler = (0.3, 0.2, -0.4)  # the constrained bones above now turn
    for bone in ("ORG-brow.T.L.001", "f_index.01.L.001"):
        goal = tail_world(rig, bone) + np.array([0.05, -0.05, 0.05])
        report = pinvik.api.drag(rig, bone, goal, chain=1)
        assert report.bones == [] and report.residual == pytest.approx(np.linalg.norm(tail_world(rig, bone) - goal),
                                                                        abs=1e-6), bone


def goal_chain():
    """A 3-bone chain B0-B2 with one PinvIK target on B2's tail, its goal the empty "Goal" off its tip."""
    obj = rigs.chain(n=3)
    goal = rigs.empty("Goal", (0.5, 0.2, 2.0))
    t = obj.pinvik.targets.add()
    t.bone, t.goal, t.chain_count = "B2", goal, 3
    return obj, goal


def test_live_goals_solve_once_when_a_goal_moves_and_never_on_their_own_writes():
    from pinvik import live_goals
    obj, goal = goal_chain()
    bpy.context.view_layer.update()
    live_goals.solves.clear()
    goal.location = (0.6, 0.1, 2.1)
    bpy.context.view_layer.update()
    assert live_goals.solves == []  # off by default
    obj.pinvik.live_goals = True
    bpy.context.view_layer.update()
    goal.location = (0.8, 0.3, 1.8)
    for _ in range(4):
        bpy.context.view_layer.update()
    assert live_goals.solves == [("Arm", 1)]
    assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.location)) <= 1e-5
    bpy.context.scene.frame_set(5)  # a frame change is not a goal a user moved
    bpy.context.view_layer.update()
    assert live_goals.solves == [("Arm", 1)]


@pytest.mark.parametrize("preference", [1.0, 0.0], ids=["preference", "no-preference"])
def test_with_the_pose_preference_a_drag_that_comes_back_leaves_the_pose_as_it_was(preference):
    """The pull towards the pose the drag started from, in the null space of the hand and the pins: a
    loop of the hand that ends where it began ends with every bone where it began (at the default 1;
    at 0.1 it takes 20 moves of the resting mouse). Without it the body keeps whatever the loop made of
    it (measured: 0.16 rad on some bone, 0.07 on the spine)."""
    obj = pinned_metarig()
    obj.pinvik.drag_preference = preference
    before = [pb.matrix_basis.to_quaternion() for pb in obj.pose.bones]
    session = DragSession(obj, "hand.L")
    start = rigs.f64(session.grabbed)
    inward = rigs.f64(obj.matrix_world @ obj.pose.bones["spine"].head) - start
    u = inward / np.linalg.norm(inward)
    v = np.cross(u, (0.0, 0.0, 1.0))
    v /= np.linalg.norm(v)
    from pinvik.drag_operator import MOVE_ITERATIONS
    for a in np.linspace(0.0, 2 * np.pi, 60):  # mouse moves: a 15 cm loop bending in towards the body
        report = session.step(start + 0.15 * ((1 - np.cos(a)) * u + np.sin(a) * v), MOVE_ITERATIONS)
        assert max(report.pins.values()) <= 1e-5
    for _ in range(5):  # the mouse rests where the drag began
        report = session.step(start, MOVE_ITERATIONS)
    assert report.converged
    left = max(a.rotation_difference(pb.matrix_basis.to_quaternion()).angle
               for a, pb in zip(before, obj.pose.bones))
    assert (left <= 1e-4) if preference else (left >= 0.01)


def test_the_limb_does_the_reaching_and_the_spine_turns_only_as_far_as_it_must():
    """The pull towards the start pose (and the steps) weigh each bone by how much of the rig it carries
    and how far it is from the dragged bone. With every bone weighed alike the spine turned 0.275 rad on
    this drag and the forearm 0.11, and the pinned right arm bent by as much as the dragged one."""
    obj = pinned_metarig()
    before = {pb.name: pb.matrix_basis.to_quaternion() for pb in obj.pose.bones}
    session = DragSession(obj, "forearm.L")
    start = rigs.f64(session.grabbed)
    goal = moved(obj, start, [-0.08, 0.0, 0.15])
    from pinvik.drag_operator import MOVE_ITERATIONS
    for k in range(1, 31):
        report = session.step(start + (goal - start) * min(k, 20) / 20, MOVE_ITERATIONS)
    assert report.converged
    turn = {n: q.rotation_difference(obj.pose.bones[n].matrix_basis.to_quaternion()).angle for n, q in before.items()}
    spine = max(turn[n] for n in ("spine", "spine.001", "spine.002", "spine.003"))
    arm = max(turn[n] for n in ("forearm.L", "upper_arm.L", "shoulder.L"))
    pinned_arm = max(turn[n] for n in ("forearm.R", "upper_arm.R", "shoulder.R"))
    assert spine <= 0.1 * arm and pinned_arm <= 0.1 * arm, (spine, pinned_arm, arm)


def test_a_hand_made_chain_drags_with_a_pinned_bone_in_its_middle():
    """B1's tail (the joint between B1 and B2) pinned: the drag of B3's tail turns B2 and B3 about it,
    and B0 and B1 may turn only as far as they keep it."""
    obj = rigs.chain(n=4)
    pinvik.api.pin(obj, "B1")
    joint = tail_world(obj, "B1")
    goal = tail_world(obj, "B3") + np.array([0.6, 0.3, -0.4])
    report = pinvik.api.drag(obj, "B3", goal)
    assert report.chain == ["B3", "B2", "B1", "B0"] and report.converged
    assert np.linalg.norm(tail_world(obj, "B3") - goal) <= 1e-5
    assert np.linalg.norm(tail_world(obj, "B1") - joint) <= 1e-5 and report.pins["B1"] <= 1e-5


def test_live_goals_follow_the_file_and_a_deleted_armature():
    """The option is saved with the armature: after the file is opened again its goals are live (the first
    update takes them as they are); a deleted armature drops out without an error."""
    from pinvik import live_goals
    obj, goal = goal_chain()
    obj.pinvik.live_goals = True
    path = os.path.join(tempfile.mkdtemp(prefix="pinvik-live-"), "live.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj, goal = bpy.data.objects["Arm"], bpy.data.objects["Goal"]
    live_goals.solves.clear()
    bpy.context.view_layer.update()
    goal.location = (0.7, 0.1, 1.9)
    for _ in range(3):
        bpy.context.view_layer.update()
    assert live_goals.solves == [("Arm", 1)]
    assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.location)) <= 1e-5
    bpy.data.objects.remove(obj)
    goal.location = (0.6, 0.0, 2.0)
    bpy.context.view_layer.update()
    assert live_goals.solves == [("Arm", 1)]


def live_arm(goal_bone=False):
    """A 3-bone chain whose target's goal is an empty (or, goal_bone, a bone G of the same armature off
    the chain), with live goals on and auto-keying on."""
    obj, _ = goal_chain()
    t = obj.pinvik.targets[0]
    if goal_bone:
        bpy.ops.object.mode_set(mode='EDIT')
        r = obj.data.edit_bones.new("R")
        r.head, r.tail = (1.0, 0.0, 0.0), (1.0, 0.0, 1.0)
        g = obj.data.edit_bones.new("G")
        g.head, g.tail, g.parent, g.use_connect = (1.0, 0.0, 1.0), (1.0, 0.0, 1.5), r, True
        bpy.ops.object.mode_set(mode='POSE')
        t.goal, t.goal_bone = obj, "G"
    bpy.context.scene.tool_settings.use_keyframe_insert_auto = True
    obj.pinvik.live_goals = True
    bpy.context.view_layer.update()
    return obj


def keyed(obj):
    ad = obj.animation_data
    return [] if ad is None or ad.action is None else \
        [fc.data_path for fc in pinvik.keyframes.object_fcurves(obj, ad.action)]


def test_live_goals_leave_a_dragged_armature_alone_so_esc_restores_it():
    """The dragged bone is the goal of a live target: nothing is solved while the drag runs, and Esc
    leaves every channel as it was and no key."""
    from pinvik import live_goals
    obj = live_arm(goal_bone=True)
    try:
        before = channels(obj)
        live_goals.solves.clear()
        session = DragSession(obj, "G", chain=2)
        start = rigs.f64(session.grabbed)
        for k in range(1, 6):
            session.step(start + 0.05 * k * np.array([-1.0, 0.3, 0.0]))
            bpy.context.view_layer.update()
        assert live_goals.solves == []
        session.cancel()
        for _ in range(2):
            bpy.context.view_layer.update()
        assert channels(obj) == before and keyed(obj) == []
        obj.pose.bones["R"].location = (0.0, 0.0, -0.3)  # the drag over, the goal's move is solved again
        bpy.context.view_layer.update()
        assert live_goals.solves == [("Arm", 1)]
    finally:
        bpy.context.scene.tool_settings.use_keyframe_insert_auto = False


def test_live_goals_key_once_a_transform_is_over_and_a_cancelled_one_leaves_the_pose_as_it_was(monkeypatch):
    """A transform moving the goal (told by Window.modal_operators, here stood in for): its solves write
    no key while it runs; when it ends with the goal back where it began (a cancel), the pose is as it
    was bit for bit; when it ends elsewhere, the bones it turned are keyed once, as they are."""
    from pinvik import live_goals
    obj = live_arm()
    goal = obj.pinvik.targets[0].goal
    try:
        before = channels(obj)
        running = [True]
        monkeypatch.setattr(live_goals, "_transform_running", lambda: running[0])
        live_goals.solves.clear()
        for location in ((0.8, 0.3, 1.8), (0.9, 0.1, 1.6), (0.5, 0.2, 2.0)):  # out and back: a cancel
            goal.location = location
            bpy.context.view_layer.update()
        assert len(live_goals.solves) == 2 and keyed(obj) == []
        assert channels(obj) == before
        running[0] = False
        live_goals.finish()
        assert keyed(obj) == [] and channels(obj) == before
        running[0] = True
        goal.location = (0.8, 0.3, 1.8)
        bpy.context.view_layer.update()
        assert keyed(obj) == []  # still moving
        assert bpy.app.timers.is_registered(live_goals._poll)  # it looks again until the transform is over
        assert live_goals._poll() == 0.1
        running[0] = False
        assert live_goals._poll() is None
        assert set(keyed(obj)) == {f'pose.bones["B{i}"].rotation_quaternion' for i in range(3)}
        posed = channels(obj)
        bpy.context.scene.frame_set(1)
        assert channels(obj) == posed  # the keys replay the pose
        assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.location)) <= 1e-5
    finally:
        bpy.context.scene.tool_settings.use_keyframe_insert_auto = False


def test_a_duplicated_armature_with_live_goals_is_live_too():
    from pinvik import live_goals
    obj, goal = goal_chain()
    obj.pinvik.live_goals = True
    bpy.context.view_layer.update()
    copy = obj.copy()
    copy.name = "Arm.copy"
    bpy.context.scene.collection.objects.link(copy)
    bpy.context.view_layer.update()
    live_goals.solves.clear()
    goal.location = (0.7, 0.1, 1.9)
    for _ in range(3):
        bpy.context.view_layer.update()
    assert sorted(live_goals.solves) == [("Arm", 1), ("Arm.copy", 1)]
    assert np.linalg.norm(tail_world(copy, "B2") - rigs.f64(goal.location)) <= 1e-5


def test_pins_are_drawn_only_for_the_bones_the_armature_shows():
    """compat.bone_shown, which the pin rings go by: a hidden bone (as H hides it), one whose every bone
    collection is hidden (3.4: layer), and one in a shown collection under a hidden parent are not."""
    obj = rigs.chain(n=4)
    bones, pose_bones = obj.data.bones, obj.pose.bones
    assert all(pinvik.compat.bone_shown(pb) for pb in pose_bones)
    for pb in pose_bones:
        pinvik.compat.select_bone(obj, pb.name, pb.name == "B0")
    bpy.ops.pose.hide()
    if hasattr(bones["B1"], "collections"):
        def only(bone, collection):
            collection.assign(bone)
            for c in list(bone.collections):
                if c != collection:
                    c.unassign(bone)
        hidden = obj.data.collections.new("Hidden")
        only(bones["B1"], hidden)
        hidden.is_visible = False
        if hasattr(hidden, "is_visible_effectively"):  # 4.1+: nested collections
            parent = obj.data.collections.new("Parent")
            child = obj.data.collections.new("Child", parent=parent)
            only(bones["B2"], child)
            parent.is_visible = False
        else:
            only(bones["B2"], hidden)
    else:
        bones["B1"].layers = [i == 5 for i in range(32)]
        bones["B2"].layers = [i == 5 for i in range(32)]
    assert [pinvik.compat.bone_shown(pb) for pb in pose_bones] == [False, False, False, True]
    if pinvik.compat.POSE_BONE_HIDE:  # 5.0+: Bone.hide hides a bone in Edit Mode only, not in Pose Mode
        bones["B3"].hide = True
        bpy.ops.pose.select_all(action='SELECT')  # Pose Mode still shows it: select all takes it
        assert pinvik.compat.bone_selected(obj, "B3") and pinvik.compat.bone_shown(pose_bones["B3"])
        pose_bones["B3"].hide = True
        assert not pinvik.compat.bone_shown(pose_bones["B3"])


def test_live_goals_write_nothing_when_the_keys_they_owe_could_not_be_written(capsys):
    """Auto-keying on and the chain's F-curves locked: the goal's move is refused before the pose is
    written (it would snap back at the next frame change), not keyed later or lost half-way."""
    from pinvik import live_goals
    obj = live_arm()
    goal = obj.pinvik.targets[0].goal
    try:
        pinvik.keyframes.key_rotations_now(obj, list(obj.pose.bones))
        curves = pinvik.keyframes.object_fcurves(obj, obj.animation_data.action)
        for fc in curves:
            fc.lock = True
        bpy.context.view_layer.update()
        before = channels(obj)
        live_goals.solves.clear()
        goal.location = (0.8, 0.3, 1.8)
        for _ in range(3):
            bpy.context.view_layer.update()
        assert live_goals.solves == [] and channels(obj) == before
        assert [len(fc.keyframe_points) for fc in curves] == [1] * len(curves)
        assert "is locked; unlock it to key it" in capsys.readouterr().out  # refused, not skipped
        for fc in curves:
            fc.lock = False
        goal.location = (0.7, 0.2, 1.9)
        bpy.context.view_layer.update()
        assert live_goals.solves == [("Arm", 1)] and channels(obj) != before
    finally:
        bpy.context.scene.tool_settings.use_keyframe_insert_auto = False


@pytest.mark.parametrize("tie", ["empty-on-chain", "driver", "armature", "copy-scale"])
def test_a_pin_tied_to_the_dragged_chain_is_refused_and_one_that_only_copies_its_scale_holds(tie):
    obj = rigs.chain(n=3)
    bpy.ops.object.mode_set(mode='EDIT')
    p = obj.data.edit_bones.new("P")
    p.head, p.tail = (1.0, 0.0, 0.0), (1.0, 0.0, 0.5)
    bpy.ops.object.mode_set(mode='POSE')
    pb = obj.pose.bones["P"]
    if tie == "empty-on-chain":  # P copies the location of an empty that hangs on B1
        hook = rigs.empty("Hook", (0.0, 0.0, 2.0))
        hook.parent, hook.parent_type, hook.parent_bone = obj, 'BONE', "B1"
        con = pb.constraints.new('COPY_LOCATION')
        con.target = hook
    elif tie == "driver":  # P's location follows B1's rotation
        fc = pb.driver_add("location", 0)
        var = fc.driver.variables.new()
        var.type = 'TRANSFORMS'
        var.targets[0].id, var.targets[0].bone_target = obj, "B1"
        var.targets[0].transform_type = 'ROT_X'
        fc.driver.expression = var.name
    elif tie == "armature":
        con = pb.constraints.new('ARMATURE')
        t = con.targets.new()
        t.target, t.subtarget = obj, "B1"
    else:
        con = pb.constraints.new('COPY_SCALE')
        con.target, con.subtarget = obj, "B1"
    pinvik.api.pin(obj, "P")
    pinned_at = tail_world(obj, "P")
    goal = tail_world(obj, "B2") + np.array([0.6, 0.4, -0.5])
    before = channels(obj)
    if tie == "copy-scale":  # the drag turns B1 and keeps its scale: P stays
        report = pinvik.api.drag(obj, "B2", goal)
        assert report.converged and np.linalg.norm(tail_world(obj, "P") - pinned_at) <= 1e-6
    else:
        with pytest.raises(PinvikError, match=r"Pin 'P' cannot be held.*follow 'B1'"):
            pinvik.api.drag(obj, "B2", goal)
        assert channels(obj) == before


def test_live_goals_come_back_with_the_add_on():
    """Disabled and enabled again on a file in use: the armatures with the option on are live again."""
    from pinvik import live_goals
    obj, goal = goal_chain()
    obj.pinvik.live_goals = True
    bpy.context.view_layer.update()
    live_goals.unregister()
    live_goals.register()
    bpy.context.view_layer.update()
    live_goals.solves.clear()
    goal.location = (0.7, 0.1, 1.9)
    for _ in range(3):
        bpy.context.view_layer.update()
    assert live_goals.solves == [("Arm", 1)]


@pytest.mark.parametrize("rig", ["metarig", "rigify"])
def test_random_drags_report_what_blender_shows_and_never_fail_otherwise_than_by_name(rig):
    """A sweep over the metarig, and over the generated Rigify rig with its chest turned (so the bones its
    constraints carry are not where their channels put them): random bones (face, fingers, limbs, spine,
    mechanism bones), pins (some holding their rotation), chain lengths, tail or head. Each drag either
    is refused by name or reports the residual Blender shows for the dragged point and for every pin (a
    pin it cannot hold is reported, not hidden)."""
    rng = np.random.default_rng(11)
    if rig == "rigify":
        obj = rigs.rigify_rig()
        bpy.ops.object.mode_set(mode='POSE')
        chest = obj.pose.bones["chest"]
        chest.rotation_mode, chest.rotation_euler = 'XYZ', (0.3, 0.2, -0.4)
    else:
        obj = rigs.metarig()
    names = [pb.name for pb in obj.pose.bones]
    done = 0
    for _ in range(40 if rig == "metarig" else 120):
        pinvik.api.unpin_all(obj)
        for p in rng.choice(names, size=int(rng.integers(0, 4)), replace=False):
            pinvik.api.pin(obj, str(p), rotation=bool(rng.integers(2)))
        bone, use_tail, chain = str(rng.choice(names)), bool(rng.integers(3)), int(rng.integers(0, 6))
        pins = {n: tail_world(obj, n) for n in pinvik.pins.pinned(obj)}
        pb = obj.pose.bones[bone]
        goal = rigs.f64(obj.matrix_world @ (pb.tail if use_tail else pb.head)) + rng.normal(scale=0.1, size=3)
        try:
            report = pinvik.api.drag(obj, bone, goal, use_tail=use_tail, chain=chain)
        except PinvikError:
            continue
        bpy.context.view_layer.update()
        shown = rigs.f64(obj.matrix_world @ (pb.tail if use_tail else pb.head))
        assert np.linalg.norm(shown - goal) == pytest.approx(report.residual, abs=2e-5), (bone, use_tail, chain)
        for name, before in pins.items():
            if name == bone and use_tail:
                continue  # grabbed by its tail: the drag moves it
            moved_by = np.linalg.norm(tail_world(obj, name) - before)
            assert moved_by == pytest.approx(report.pins[name], abs=2e-5), (name, bone)
        done += 1
    assert done >= (30 if rig == "metarig" else 15)  # most Rigify bones are refused: constraints act on them
