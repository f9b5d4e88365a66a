"""pinvik.solve and pinvik.api.solve inside Blender: goals reached as Blender evaluates them, the user's
other data untouched, bad input refused with a named reason and nothing changed."""
import math

import bpy
import numpy as np
import pytest
from mathutils import Quaternion, Vector

import pinvik
import rigs
from pinvik.errors import PinvikError


def tail_world(obj, bone):
    bpy.context.view_layer.update()
    return rigs.f64(obj.matrix_world @ obj.pose.bones[bone].tail)


def add_target(obj, bone, goal, chain=0, **kw):
    t = obj.pinvik.targets.add()
    t.bone, t.goal, t.chain_count = bone, goal, chain
    for k, v in kw.items():
        setattr(t, k, v)
    return t


def snapshot(obj):
    return [(tuple(pb.rotation_quaternion), tuple(pb.rotation_euler), tuple(pb.rotation_axis_angle),
             tuple(pb.location), tuple(pb.scale)) for pb in obj.pose.bones]


def test_solve_reaches_goal_in_world_space_with_armature_transform():
    obj = rigs.chain(n=3)
    obj.location, obj.rotation_euler, obj.scale = (1.0, -2.0, 0.5), (0.3, 0.2, 1.0), (2.0, 2.0, 2.0)
    goal = rigs.empty("Goal", (2.5, -1.0, 4.0))
    add_target(obj, "B2", goal)
    report = pinvik.api.solve(obj)
    assert report.converged
    world_err = np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.location))
    assert world_err <= 2e-5 * 2  # residual is in armature units; the armature is scaled by 2
    assert report.residuals[0] <= 1e-5 and obj.pinvik.targets[0].residual == pytest.approx(report.residuals[0])
    assert set(report.bones) == {"B0", "B1", "B2"}


@pytest.mark.parametrize("mode", ['QUATERNION', 'XYZ', 'YXZ', 'ZYX', 'AXIS_ANGLE'])
def test_every_rotation_mode_is_written(mode):
    obj = rigs.chain(n=3)
    for pb in obj.pose.bones:
        pb.rotation_mode = mode
    goal = rigs.empty("Goal", (0.8, 0.5, 2.2))
    add_target(obj, "B2", goal)
    pinvik.api.solve(obj)
    assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.location)) <= 1e-5
    for pb in obj.pose.bones:
        assert pb.location.length == 0 and (pb.scale - Vector((1, 1, 1))).length < 1e-6


def test_quaternion_sign_and_euler_continuity():
    obj = rigs.chain(n=2)
    q_bone, e_bone = obj.pose.bones["B0"], obj.pose.bones["B1"]
    q_bone.rotation_quaternion = -Quaternion((1, 0, 0), 0.2)      # the negative hemisphere
    e_bone.rotation_mode = 'XYZ'
    e_bone.rotation_euler = (2 * math.pi + 0.1, 0.0, 0.0)        # past a full turn
    goal = rigs.empty("Goal", (0.3, 0.4, 1.8))
    add_target(obj, "B1", goal)
    before_q = q_bone.rotation_quaternion.copy()
    pinvik.api.solve(obj)
    assert q_bone.rotation_quaternion.dot(before_q) > 0
    assert e_bone.rotation_euler.x > math.pi  # stayed near 2 pi, no jump back


def test_operator_solves_and_reports():
    obj = rigs.chain(n=3)
    goal = rigs.empty("Goal", (0.5, 0.5, 2.0))
    add_target(obj, "B2", goal)
    before = snapshot(obj)
    assert bpy.ops.pinvik.solve() == {'FINISHED'}  # undo needs a window: tests/gui checks it
    assert snapshot(obj) != before
    assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.location)) <= 1e-5


def test_selected_bones_choose_targets():
    obj = rigs.chain(n=3)
    a, b = rigs.empty("A", (0.5, 0.5, 2.0)), rigs.empty("B", (0.3, 0.0, 1.5))
    add_target(obj, "B2", a)
    add_target(obj, "B1", b, chain=1)
    for bone in obj.data.bones:
        pinvik.compat.select_bone(obj, bone.name, bone.name == "B1")
    chosen = pinvik.api.enabled_targets(obj, selected_only=True)
    assert [t.bone for t in chosen] == ["B1"]
    for bone in obj.data.bones:
        pinvik.compat.select_bone(obj, bone.name, False)
    assert len(pinvik.api.enabled_targets(obj, selected_only=True)) == 2


def test_solve_button_moves_only_the_selected_bones_targets():
    """Two targets on one chain: with one effector selected, Solve moves that target's chain only; with
    none selected, both (bone selection lives on Bone up to 4.5 and on PoseBone from 5.0)."""
    obj = rigs.chain("Rig", n=4)
    a, b = rigs.empty("A", (0.6, 0.4, 3.2)), rigs.empty("B", (0.3, 0.2, 1.7))
    add_target(obj, "B3", a, chain=2)
    add_target(obj, "B1", b, chain=2)
    bpy.context.view_layer.objects.active = obj
    for bone in obj.data.bones:
        pinvik.compat.select_bone(obj, bone.name, bone.name == "B3")
    assert pinvik.compat.selected_bone_names(obj) == ["B3"]
    before = snapshot(obj)
    assert bpy.ops.pinvik.solve() == {'FINISHED'}
    after = snapshot(obj)
    assert [i for i in range(4) if after[i] != before[i]] == [2, 3]  # the B3 target's chain only
    assert np.linalg.norm(tail_world(obj, "B3") - rigs.f64(a.location)) <= 1e-5
    assert obj.pinvik.targets[1].residual == -1.0  # not solved
    for bone in obj.data.bones:
        pinvik.compat.select_bone(obj, bone.name, False)
    assert bpy.ops.pinvik.solve() == {'FINISHED'}
    assert np.linalg.norm(tail_world(obj, "B1") - rigs.f64(b.location)) <= 1e-5
    assert np.linalg.norm(tail_world(obj, "B3") - rigs.f64(a.location)) <= 1e-5


def ik_limb_scene():
    """The metarig with IK constraints on both arms and legs (chain 2) towards empties."""
    obj = rigs.metarig()
    goals = {}
    for bone, offset in (("forearm.L", (-0.15, -0.2, -0.1)), ("forearm.R", (0.15, -0.25, -0.05)),
                         ("shin.L", (0.05, -0.1, 0.15)), ("shin.R", (-0.05, 0.1, 0.2))):
        tail = obj.matrix_world @ obj.pose.bones[bone].tail
        goals[bone] = rigs.empty(f"goal.{bone}", tail + Vector(offset))
        con = obj.pose.bones[bone].constraints.new('IK')
        con.target, con.chain_count = goals[bone], 2
    bpy.context.view_layer.update()
    return obj, goals


def test_targets_from_constraints_match_or_beat_blender_standard_solver():
    obj, goals = ik_limb_scene()
    blender_err = {b: np.linalg.norm(tail_world(obj, b) - rigs.f64(g.location)) for b, g in goals.items()}
    assert bpy.ops.pinvik.targets_from_constraints() == {'FINISHED'}
    assert sorted(t.bone for t in obj.pinvik.targets) == sorted(goals)
    assert all(t.chain_count == 2 and t.goal == goals[t.bone] for t in obj.pinvik.targets)
    for pb in obj.pose.bones:
        for con in pb.constraints:
            con.mute = True
    report = pinvik.api.solve(obj)
    assert report.converged
    for bone, goal in goals.items():
        ours = np.linalg.norm(tail_world(obj, bone) - rigs.f64(goal.location))
        assert ours <= max(blender_err[bone], 1e-5), (bone, ours, blender_err[bone])


def test_keyframes_inserted_at_current_frame():
    obj = rigs.chain(n=2)
    goal = rigs.empty("Goal", (0.4, 0.2, 1.7))
    add_target(obj, "B1", goal)
    bpy.context.scene.frame_set(7)
    pinvik.api.solve(obj, insert_keyframes=True)
    keyed = bpy.context.view_layer.update() or tail_world(obj, "B1")
    obj.pose.bones["B0"].rotation_quaternion = (1, 0, 0, 0)
    obj.pose.bones["B1"].rotation_quaternion = (1, 0, 0, 0)
    bpy.context.scene.frame_set(7)  # the keys drive the pose back
    np.testing.assert_allclose(tail_world(obj, "B1"), keyed, atol=1e-6)


# --- bad input: a clear error, and nothing changed -------------------------------------------------------

def check_refused(obj, match):
    before = snapshot(obj)
    with pytest.raises(PinvikError, match=match):
        pinvik.api.solve(obj)
    assert snapshot(obj) == before
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.pinvik.solve()
    assert snapshot(obj) == before


def test_deleted_goal_is_refused():
    obj = rigs.chain(n=3)
    goal = rigs.empty("Goal", (0.5, 0.5, 2.0))
    add_target(obj, "B2", goal)
    bpy.data.objects.remove(goal)
    check_refused(obj, r"Target 1 \('B2'\) has no goal object")


def test_missing_or_renamed_effector_is_refused():
    obj = rigs.chain(n=3)
    add_target(obj, "B2", rigs.empty("Goal", (0.5, 0.5, 2.0)))
    obj.data.bones["B2"].name = "Hand"
    check_refused(obj, r"effector bone 'B2' is not a bone")


def test_no_targets_is_refused():
    obj = rigs.chain(n=3)
    check_refused(obj, "no enabled PinvIK targets")


def test_non_finite_goal_is_refused():
    obj = rigs.chain(n=3)
    goal = rigs.empty("Goal", (0.5, 0.5, 2.0))
    goal.location = (float("nan"), 0.0, 0.0)
    add_target(obj, "B2", goal)
    check_refused(obj, "non-finite")


def test_edit_mode_is_refused():
    obj = rigs.chain(n=3)
    add_target(obj, "B2", rigs.empty("Goal", (0.5, 0.5, 2.0)))
    bpy.ops.object.mode_set(mode='EDIT')
    with pytest.raises(PinvikError, match="Edit Mode"):
        pinvik.api.solve(obj)


def test_linked_armature_is_refused(tmp_path):
    obj = rigs.chain(n=3)
    path = str(tmp_path / "lib.blend")
    bpy.data.libraries.write(path, {obj}, fake_user=True)
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    with bpy.data.libraries.load(path, link=True) as (src, dst):
        dst.objects = ["Arm"]
    linked = dst.objects[0]
    bpy.context.scene.collection.objects.link(linked)
    with pytest.raises(PinvikError, match="linked from a library"):
        pinvik.api.solve(linked)


@pytest.mark.parametrize("pole_angle", [0.0, -math.pi / 2, 1.0])
def test_pole_target_bends_like_blender(pole_angle):
    obj = rigs.chain(n=2)
    goal = rigs.empty("Goal", (0.3, 0.2, 1.6))
    pole = rigs.empty("Pole", (1.5, -1.0, 1.0))
    con = obj.pose.bones["B1"].constraints.new('IK')
    con.target, con.pole_target, con.pole_angle, con.chain_count = goal, pole, pole_angle, 2
    bpy.context.view_layer.update()
    blender_elbow = tail_world(obj, "B0")
    blender_err = np.linalg.norm(tail_world(obj, "B1") - rigs.f64(goal.location))
    bpy.ops.pinvik.targets_from_constraints()
    t = obj.pinvik.targets[0]
    assert t.pole == pole and t.pole_angle == pytest.approx(pole_angle)
    con.mute = True
    pinvik.api.solve(obj)
    assert np.linalg.norm(tail_world(obj, "B1") - rigs.f64(goal.location)) <= max(blender_err, 1e-5)
    flat = pole_rule_holds(obj, "B0", rigs.f64(goal.location), rigs.f64(pole.location), pole_angle)
    # Ball joints leave the twist free, so the elbow may sit elsewhere than Blender's, but on its side.
    head = rigs.f64(obj.pose.bones["B0"].head)
    assert flat(tail_world(obj, "B0") - head).dot(flat(blender_elbow - head)) > 0.9


def pole_rule_holds(obj, root_bone, goal, pole, pole_angle):
    """Blender's rule, exactly: the root's unit X cos(a) + Z sin(a), seen along root->goal, points at the pole
    (armature at the origin). Returns the projection onto the plane across that axis."""
    root = obj.pose.bones[root_bone].matrix
    head = rigs.f64(root.translation)
    axis = (goal - head) / np.linalg.norm(goal - head)
    flat = lambda v: (v - axis * axis.dot(v)) / np.linalg.norm(v - axis * axis.dot(v))  # noqa: E731
    unit = lambda v: rigs.f64(v) / np.linalg.norm(rigs.f64(v))  # noqa: E731 (Blender's IK normalises the axes)
    up = unit(root.col[0][:3]) * math.cos(pole_angle) + unit(root.col[2][:3]) * math.sin(pole_angle)
    assert flat(up).dot(flat(pole - head)) > 1 - 1e-9
    return flat


def test_target_add_uses_active_bone_and_selected_goal():
    obj = rigs.chain(n=3)
    goal = rigs.empty("Goal", (0.5, 0.5, 2.0))
    for o in bpy.context.scene.objects:
        o.select_set(False)
    obj.data.bones.active = obj.data.bones["B2"]
    goal.select_set(True)
    obj.select_set(True)
    assert bpy.ops.pinvik.target_add() == {'FINISHED'}
    t = obj.pinvik.targets[0]
    assert (t.bone, t.goal, t.goal_bone, t.chain_count) == ("B2", goal, "", 2)
    goal.select_set(False)
    pinvik.compat.select_bone(obj, "B0")  # no other object: another selected bone is the goal
    assert bpy.ops.pinvik.target_add() == {'FINISHED'}
    t = obj.pinvik.targets[1]
    assert (t.bone, t.goal, t.goal_bone) == ("B2", obj, "B0")
    pinvik.compat.select_bone(obj, "B0", False)
    with pytest.raises(RuntimeError, match="Select a goal too"):
        bpy.ops.pinvik.target_add()
    assert len(obj.pinvik.targets) == 2


def test_reports_name_the_targets_that_did_not_reach():
    """Independent targets solve apart: the arm that can reach does, beside one that cannot, and the
    reports say which is which (per target, API and bake)."""
    obj = rigs.metarig()
    tail, shoulder = obj.pose.bones["forearm.L"].tail, obj.pose.bones["upper_arm.L"].head
    near_goal = rigs.empty("Near", obj.matrix_world @ (tail.lerp(shoulder, 0.3) + Vector((0.0, -0.05, 0.05))))
    add_target(obj, "forearm.L", near_goal, chain=2)
    add_target(obj, "forearm.R", rigs.empty("Far", (-9.0, 0.0, 1.0)), chain=2)
    report = pinvik.api.solve(obj)
    assert report.target_converged.tolist() == [True, False] and not report.converged
    assert report.residuals[0] <= 1e-5
    baked = pinvik.api.bake(obj, 1, 3)
    assert baked.target_converged.shape == (3, 2) and baked.target_converged[:, 0].all()
    assert baked.summary()["frames_not_converged_per_target"] == {"forearm.L": 0, "forearm.R": 3}


def test_the_restarts_setting_reaches_the_solver():
    """Limits that keep every bone within 0.01 rad of its rest: a goal within the chain's length but out
    of what the limits allow costs the first run only with Restarts 0, and restarts after it by default."""
    obj = rigs.chain("Arm", n=3)
    for pb in obj.pose.bones:
        pb.use_ik_limit_x = pb.use_ik_limit_y = pb.use_ik_limit_z = True
        pb.ik_min_x = pb.ik_min_y = pb.ik_min_z = -0.01
        pb.ik_max_x = pb.ik_max_y = pb.ik_max_z = 0.01
    add_target(obj, "B2", rigs.empty("Goal", (1.5, 0.0, 1.5)))
    assert obj.pinvik.restarts == 20
    many = pinvik.api.solve(obj)
    for pb in obj.pose.bones:
        pb.rotation_quaternion = (1, 0, 0, 0)
    obj.pinvik.restarts = 0
    none = pinvik.api.solve(obj)
    assert not many.converged and not none.converged
    assert none.iterations < many.iterations  # the same first run, then restarts only by default


def _two_ik_constraints(obj, driven=True):
    """Rigify's pole switch in small: two IK constraints on the tip, a driver muting the first while the
    object's "pole" property is on, the second muted the other way round; without `driven`, both
    unmuted and no driver."""
    obj["pole"] = 0.0
    a, b = rigs.empty("GoalA", (0.4, 0.3, 2.2)), rigs.empty("GoalB", (-0.5, 0.2, 2.0))
    made = []
    for name, goal, expression in (("IK", a, "pole > 0.5"), ("IK.001", b, "pole < 0.5")):
        con = obj.pose.bones["B2"].constraints.new('IK')
        con.name, con.target, con.chain_count = name, goal, 2
        made.append(con)
        if not driven:
            continue
        drv = con.driver_add("mute").driver
        drv.type = 'SCRIPTED'
        var = drv.variables.new()
        var.name, var.type = "pole", 'SINGLE_PROP'
        var.targets[0].id, var.targets[0].data_path = obj, '["pole"]'
        drv.expression = expression
    bpy.context.view_layer.update()
    return made, (a, b)


def test_from_ik_constraints_enables_only_the_constraints_that_act_now():
    obj = rigs.chain("Arm", n=3)
    (ik, ik_pole), _ = _two_ik_constraints(obj)
    assert not ik.mute and ik_pole.mute  # the drivers have run
    n, off = pinvik.targets.from_constraints(obj)
    assert n == 2 and off == ["B2: IK.001 (muted)"]
    assert [(t.constraint, t.enabled) for t in obj.pinvik.targets] == [("IK", True), ("IK.001", False)]
    obj["pole"] = 1.0  # the switch: the drivers now mute the other one
    obj.update_tag()  # a custom property change alone does not run the drivers again
    bpy.context.view_layer.update()
    assert not ik_pole.mute and ik.mute
    assert pinvik.targets.from_constraints(obj)[1] == ["B2: IK (muted)"]
    assert [(t.constraint, t.enabled) for t in obj.pinvik.targets] == [("IK", False), ("IK.001", True)]
    ik_pole.driver_remove("mute")
    ik_pole.mute, ik_pole.influence = False, 0.0
    assert pinvik.targets.from_constraints(obj)[1] == ["B2: IK (muted)", "B2: IK.001 (influence 0)"]


def test_a_bake_from_constraints_follows_a_driven_switch_frame_by_frame():
    obj = rigs.chain("Arm", n=3)
    (ik, ik_pole), (a, b) = _two_ik_constraints(obj)
    for frame, value in ((1, 0.0), (3, 0.0), (4, 1.0)):  # IK (GoalA) on frames 1-3, IK.001 (GoalB) from 4 on
        obj["pole"] = value
        obj.keyframe_insert('["pole"]', frame=frame)
    report = pinvik.api.bake(obj, 1, 6, source="constraints", after="mute")
    assert report.targets == ["B2", "B2"]
    assert report.active.tolist() == [[True, False]] * 3 + [[False, True]] * 3
    assert report.residuals.max() <= 1e-5 and not report.flips  # the switch is a cut, not a pop
    assert ik.mute and ik_pole.mute and ik.influence == 0.0 and ik_pole.influence == 0.0  # the drivers unmute
    for f, goal in ((1, a), (3, a), (4, b), (6, b)):
        bpy.context.scene.frame_set(f)
        assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.location)) <= 1e-5, f


def test_a_keyed_switch_is_followed_frame_by_frame_as_a_driven_one():
    obj = rigs.chain("Arm", n=3)
    (ik, ik_pole), (a, b) = _two_ik_constraints(obj, driven=False)
    for frame, on in ((1, 1.0), (3, 1.0), (4, 0.0)):  # IK's influence keyed: 1 on frames 1-3, 0 after
        ik.influence, ik_pole.influence = on, 1.0 - on
        ik.keyframe_insert("influence", frame=frame)
        ik_pole.keyframe_insert("influence", frame=frame)
    report = pinvik.api.bake(obj, 1, 6, source="constraints", after="mute")
    assert report.active.tolist() == [[True, False]] * 3 + [[False, True]] * 3
    for f, goal in ((2, a), (5, b)):
        bpy.context.scene.frame_set(f)
        assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.location)) <= 1e-5, f


def test_keys_that_switch_another_constraint_on_a_chain_bone_are_refused_by_name():
    obj = rigs.chain("Arm", n=3)
    add_target(obj, "B2", rigs.empty("Goal", (0.4, 0.3, 2.2)), chain=2)
    con = obj.pose.bones["B1"].constraints.new('COPY_ROTATION')
    con.target = rigs.empty("Turn", (0, 0, 0))
    for frame, value in ((1, 0.0), (5, 1.0)):  # off now, on later in the range
        con.influence = value
        con.keyframe_insert("influence", frame=frame)
    bpy.context.scene.frame_set(1)
    before = snapshot(obj)
    with pytest.raises(PinvikError, match="Bone 'B1' of 'Arm': keys switch its constraint 'Copy Rotation' \\(influence\\)"):
        pinvik.api.bake(obj, 1, 6)
    assert snapshot(obj) == before
    assert pinvik.api.solve(obj).converged  # on frame 1 it does not act: a solve of this frame is exact


def test_a_target_read_from_a_constraint_muted_since_still_bakes():
    obj = rigs.chain("Arm", n=3)
    con = obj.pose.bones["B2"].constraints.new('IK')
    con.target, con.chain_count = rigs.empty("Goal", (0.4, 0.3, 2.2)), 2
    pinvik.targets.from_constraints(obj)
    con.mute = True  # as a first bake with after="mute" leaves it
    report = pinvik.api.bake(obj, 1, 3)
    assert report.active.all() and report.residuals.max() <= 1e-5
    bpy.context.scene.frame_set(2)
    assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(con.target.location)) <= 1e-5


def test_a_switch_the_target_list_does_not_follow_is_refused_by_name():
    obj = rigs.chain("Arm", n=3)
    _two_ik_constraints(obj)
    pinvik.targets.from_constraints(obj)  # IK enabled, IK.001 disabled: the list cannot switch
    with pytest.raises(PinvikError, match="a driver switches its constraint 'IK.001' \\(mute\\).*bake from the IK "
                                          "constraints"):
        pinvik.api.bake(obj, 1, 3)


def test_of_two_ik_constraints_acting_on_one_bone_the_first_is_solved_as_in_blender():
    obj = rigs.chain("Arm", n=3)
    (ik, ik_pole), (a, b) = _two_ik_constraints(obj, driven=False)
    bpy.context.view_layer.update()
    blender = tail_world(obj, "B2")  # what Blender's IK makes of both: the first one alone
    assert np.linalg.norm(blender - rigs.f64(a.location)) <= 1e-3
    report = pinvik.api.bake(obj, 1, 3, source="constraints", after="mute")
    assert report.active.tolist() == [[True, False]] * 3
    bpy.context.scene.frame_set(2)
    assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(a.location)) <= 1e-5


def test_a_partial_ik_influence_is_refused_by_constraint_and_frame():
    obj = rigs.chain("Arm", n=3)
    con = obj.pose.bones["B2"].constraints.new('IK')
    con.target, con.influence = rigs.empty("Goal", (0.4, 0.3, 2.2)), 0.5
    before = snapshot(obj)
    with pytest.raises(PinvikError, match="'IK' has influence 0.5 at frame 1; Blender blends"):
        pinvik.api.bake(obj, 1, 3, source="constraints")
    assert snapshot(obj) == before and con.influence == 0.5 and not con.mute


def _torso_above(obj, constraint=True):
    """A Torso bone above the chain that inherits scale as AVERAGE, under a scaled root, and follows a
    Copy Rotation: Rigify's torso in small. The solver never moves it; Blender's evaluation places it."""
    bpy.ops.object.mode_set(mode='EDIT')
    eb = obj.data.edit_bones
    root = eb.new("Root")
    root.head, root.tail = (0.0, 0.0, -0.6), (0.0, 0.0, -0.3)
    torso = eb.new("Torso")
    torso.head, torso.tail, torso.parent = (0.0, 0.0, -0.3), (0.0, 0.0, 0.0), root
    eb["B0"].parent = torso
    bpy.ops.object.mode_set(mode='POSE')
    obj.data.bones["Torso"].inherit_scale = 'AVERAGE'
    obj.pose.bones["Root"].scale = (1.3, 0.8, 1.1)
    obj.pose.bones["Root"].rotation_mode = 'XYZ'
    obj.pose.bones["Root"].rotation_euler = (0.2, 0.1, -0.3)
    if constraint:
        con = obj.pose.bones["Torso"].constraints.new('COPY_ROTATION')
        con.target = rigs.empty("Turn", (0, 0, 0))
        con.target.rotation_euler = (0.0, 0.4, 0.25)
        con.mix_mode = 'ADD'
    bpy.context.view_layer.update()


@pytest.mark.parametrize("constraint", [True, False], ids=["average-scale-and-copy-rotation", "average-scale"])
def test_bones_above_the_chain_are_taken_as_blender_evaluates_them(constraint):
    obj = rigs.chain("Arm", n=3)
    _torso_above(obj, constraint)
    goal = rigs.empty("Goal", (0.0, 0.0, 0.0))
    bpy.context.view_layer.update()
    b0 = obj.matrix_world @ obj.pose.bones["B0"].head
    goal.location = b0 + Vector((0.9, 0.5, 1.1))
    add_target(obj, "B2", goal, chain=3)
    before = pose_of(obj, ("Root", "Torso"))
    report = pinvik.api.solve(obj)
    bpy.context.view_layer.update()
    assert report.converged and set(report.bones) <= {"B0", "B1", "B2"}
    assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.location)) <= 1e-5  # as Blender shows it
    assert pose_of(obj, ("Root", "Torso")) == before
    # The bake stands on the same evaluation, frame by frame.
    goal.keyframe_insert("location", frame=1)
    goal.location = b0 + Vector((-0.7, 0.6, 1.2))
    goal.keyframe_insert("location", frame=5)
    rep = pinvik.api.bake(obj, 1, 5)
    assert rep.residuals.max() <= 1e-5
    for f in (1, 3, 5):
        bpy.context.scene.frame_set(f)
        assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.matrix_world.translation)) <= 1e-5, f


INHERIT = [('FULL', True), ('FIX_SHEAR', True), ('ALIGNED', True), ('AVERAGE', True), ('NONE', True),
           ('NONE_LEGACY', True), ('FULL', False), ('AVERAGE', False)]


@pytest.mark.parametrize("scale,rotation", INHERIT, ids=[f"{s}{'' if r else '-no-rotation'}" for s, r in INHERIT])
def test_chains_across_every_inheritance_mode_solve_exactly_as_blender_shows_them(scale, rotation):
    obj = rigs.chain("Arm", n=5)
    for name in ("B1", "B3"):  # two bones of the chain inherit otherwise; scales above and inside it
        obj.data.bones[name].inherit_scale = scale
        obj.data.bones[name].use_inherit_rotation = rotation
    obj.data.bones["B2"].use_local_location = False
    for name, s in (("B0", (1.3, 1.3, 1.3)), ("B1", (0.8, 0.8, 0.8)), ("B2", (1.2, 1.2, 1.2)), ("B4", (0.7, 1.4, 0.9))):
        obj.pose.bones[name].scale = s
    goal = rigs.empty("Goal", (0.0, 0.0, 0.0))
    bpy.context.view_layer.update()
    goal.location = rigs.f64(obj.pose.bones["B4"].tail) + np.array([0.4, -0.5, -0.6])
    add_target(obj, "B4", goal, chain=4)
    report = pinvik.api.solve(obj)
    assert report.converged, report.residuals
    assert np.linalg.norm(tail_world(obj, "B4") - rigs.f64(goal.location)) <= 1e-5  # as Blender evaluates it


def test_a_non_uniform_frame_above_a_bone_that_drops_scale_is_refused_by_name():
    obj = rigs.chain("Arm", n=3)
    obj.data.bones["B2"].inherit_scale = 'ALIGNED'
    obj.pose.bones["B0"].scale = (1.0, 2.0, 0.5)  # B1 turns in a sheared, non-uniform frame
    add_target(obj, "B2", rigs.empty("Goal", (0.5, 0.3, 2.0)), chain=2)
    before = snapshot(obj)
    with pytest.raises(PinvikError, match="bone 'B1' turns in a non-uniformly scaled frame"):
        pinvik.api.solve(obj)
    assert snapshot(obj) == before


def pose_of(obj, names):
    return [tuple(obj.pose.bones[n].matrix_basis.col[i][j] for i in range(4) for j in range(4)) for n in names]
