"""pinvik.api.bake: keys that reach the goals, equal to solving frame by frame, the user's keys kept."""
import bpy
import numpy as np
import pytest

import pinvik
import rigs
from pinvik.errors import PinvikError
from test_solve import add_target, tail_world


def animated_goal(name="Goal", frames=(1, 11, 21)):
    goal = rigs.empty(name, (0.5, 0.3, 2.0))
    for f, loc in zip(frames, [(0.5, 0.3, 2.0), (-0.4, 0.6, 1.8), (0.2, -0.5, 2.3)]):
        goal.location = loc
        goal.keyframe_insert("location", frame=f)
    return goal


def pose_at(obj, frame):
    bpy.context.scene.frame_set(frame)
    return rigs.pose_matrices(obj)


@pytest.mark.parametrize("mode,start", [('QUATERNION', 'POSE'), ('XYZ', 'POSE'), ('AXIS_ANGLE', 'POSE'),
                                        ('QUATERNION', 'PREVIOUS'), ('XYZ', 'PREVIOUS')])
def test_bake_reaches_goals_and_equals_frame_by_frame(mode, start):
    """Bake From 'Keyed Pose' solves each frame from the pose it has (here the same unkeyed pose on every
    frame), as Blender's IK does; 'Previous Frame' from the frame before's solution."""
    obj = rigs.chain("Arm", n=3)
    twin = rigs.chain("Twin", n=3)
    for o in (obj, twin):
        for pb in o.pose.bones:
            pb.rotation_mode = mode
        o.pinvik.bake_start = start
    goal = animated_goal()
    add_target(obj, "B2", goal)
    add_target(twin, "B2", goal)
    held = [pb.matrix_basis.copy() for pb in twin.pose.bones]
    report = pinvik.api.bake(obj, 1, 21)
    assert report.residuals.shape == (21, 1) and report.converged.all()
    assert sorted(report.bones) == ["B0", "B1", "B2"]
    for f in range(1, 22):
        bpy.context.scene.frame_set(f)
        if start == 'POSE':
            for pb, m in zip(twin.pose.bones, held):
                pb.matrix_basis = m
        pinvik.api.solve(twin)  # no animation: the solution stays in the pose for the next frame
        baked = pose_at(obj, f)
        assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.matrix_world.translation)) <= 1e-5
        np.testing.assert_allclose(baked, rigs.pose_matrices(twin), atol=1e-5)


def test_keys_are_continuous():
    obj = rigs.chain("Arm", n=3)
    start_q = np.array([-1.0, 0.0, 0.0, 0.0])  # the rest pose, written in the negative hemisphere
    obj.pose.bones["B0"].rotation_quaternion = start_q
    obj.pose.bones["B1"].rotation_mode = 'XYZ'
    obj.pose.bones["B1"].rotation_euler = (2 * np.pi, 0.0, 0.0)  # the rest pose, a full turn around
    goal = animated_goal()
    add_target(obj, "B2", goal)
    pinvik.api.bake(obj, 1, 21)
    fcurves = {(fc.data_path, fc.array_index): fc for fc in _fcurves(obj)}
    quat = np.array([[fcurves[('pose.bones["B0"].rotation_quaternion', i)].evaluate(f) for i in range(4)]
                     for f in range(1, 22)])
    assert quat[0].dot(start_q) > 0  # the keys continue from the bone's own value
    assert (np.einsum("ij,ij->i", quat[1:], quat[:-1]) > 0).all()  # no sign flips
    euler = np.array([[fcurves[('pose.bones["B1"].rotation_euler', i)].evaluate(f) for i in range(3)]
                      for f in range(1, 22)])
    assert abs(euler[0, 0] - 2 * np.pi) < 1.0  # near the current value, not wrapped back to 0
    assert np.abs(np.diff(euler, axis=0)).max() < 1.0  # no 2 pi jumps


def _fcurves(obj):
    return pinvik.keyframes.channel_fcurves(obj.animation_data.action, obj).fcurves


def test_new_action_keeps_the_original_and_current_action_keeps_other_keys():
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    add_target(obj, "B2", goal, chain=2)
    root = obj.pose.bones["B0"]
    for f, angle in ((1, 0.0), (30, 0.4)):  # user keys: B0 (outside the chain) and B2 outside the range
        root.rotation_quaternion = (np.cos(angle), np.sin(angle), 0, 0)
        root.keyframe_insert("rotation_quaternion", frame=f)
    obj.pose.bones["B2"].keyframe_insert("rotation_quaternion", frame=40)
    original = obj.animation_data.action
    before = {(fc.data_path, fc.array_index): [tuple(k.co) for k in fc.keyframe_points] for fc in _fcurves(obj)}

    report = pinvik.api.bake(obj, 1, 21)
    assert obj.animation_data.action != original and obj.animation_data.action.name == report.action
    assert original.use_fake_user
    obj.animation_data.action = original  # the original is unchanged
    if pinvik.compat.SLOTTED:
        obj.animation_data.action_slot = original.slots[0]
    after = {(fc.data_path, fc.array_index): [tuple(k.co) for k in fc.keyframe_points] for fc in _fcurves(obj)}
    assert after == before

    pinvik.api.bake(obj, 5, 15, new_action=False)
    keys = {(fc.data_path, fc.array_index): [k.co[0] for k in fc.keyframe_points] for fc in _fcurves(obj)}
    assert keys[('pose.bones["B0"].rotation_quaternion', 0)] == [1.0, 30.0]  # outside the chain
    assert keys[('pose.bones["B2"].rotation_quaternion', 0)] == [float(f) for f in range(5, 16)] + [40.0]


def test_bake_from_constraints_mutes_them_after():
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    con = obj.pose.bones["B2"].constraints.new('IK')
    con.target = goal
    report = pinvik.api.bake(obj, 1, 21, source="constraints", after="mute")
    assert con.mute and report.converged.all()
    for f in (1, 7, 21):
        bpy.context.scene.frame_set(f)
        assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.matrix_world.translation)) <= 1e-5


def test_cancel_writes_nothing():
    obj = rigs.chain("Arm", n=3)
    add_target(obj, "B2", animated_goal())
    with pytest.raises(PinvikError, match="cancelled"):
        pinvik.api.bake(obj, 1, 21, should_cancel=lambda: True)
    assert obj.animation_data is None or obj.animation_data.action is None


def test_the_solve_is_cancellable_and_its_chunks_change_nothing(monkeypatch):
    """The solve runs in chunks of frames, each starting from the frame before it: bit-identical to
    one solve of the whole range, and a cancel between chunks writes nothing."""
    obj = rigs.chain("Arm", n=3)
    add_target(obj, "B2", animated_goal())
    monkeypatch.setattr(pinvik.bake, "SOLVE_CHUNK", 4)
    seen = []

    def cancel_while_solving():
        return bool(seen) and seen[-1] > pinvik.bake.SAMPLING_SHARE
    with pytest.raises(PinvikError, match="cancelled"):
        pinvik.api.bake(obj, 1, 21, should_cancel=cancel_while_solving, progress=seen.append)
    assert pinvik.bake.SAMPLING_SHARE < seen[-1] < 1 and obj.animation_data is None
    monkeypatch.setattr(pinvik.bake, "SOLVE_CHUNK", 1000)
    whole = pinvik.api.bake(obj, 1, 21, new_action=False)
    keys = [list(fc.keyframe_points) for fc in pinvik.keyframes.channel_fcurves(obj.animation_data.action, obj).fcurves]
    whole_keys = [[tuple(k.co) for k in fcs] for fcs in keys]
    monkeypatch.setattr(pinvik.bake, "SOLVE_CHUNK", 4)
    obj.animation_data.action = None
    for pb in obj.pose.bones:  # the same start as the first bake
        pb.rotation_quaternion = (1, 0, 0, 0)
    progress = []
    chunked = pinvik.api.bake(obj, 1, 21, new_action=False, progress=progress.append)
    np.testing.assert_array_equal(chunked.residuals, whole.residuals)
    np.testing.assert_array_equal(chunked.iterations, whole.iterations)
    assert len([f for f in progress if f > pinvik.bake.SAMPLING_SHARE]) == 6  # 21 frames in chunks of 4
    assert progress == sorted(progress) and progress[-1] == pytest.approx(1.0)
    keys = [list(fc.keyframe_points) for fc in pinvik.keyframes.channel_fcurves(obj.animation_data.action, obj).fcurves]
    assert [[tuple(k.co) for k in fcs] for fcs in keys] == whole_keys


def test_bad_range_is_refused():
    obj = rigs.chain("Arm", n=3)
    add_target(obj, "B2", animated_goal())
    with pytest.raises(PinvikError, match="is empty"):
        pinvik.api.bake(obj, 10, 5)


def test_bake_operator_bakes_every_selected_armature():
    arms = [rigs.chain(name, n=3) for name in ("ArmA", "ArmB")]
    goal = animated_goal()
    for a in arms:
        add_target(a, "B2", goal)
        a.select_set(True)
    assert bpy.ops.pinvik.bake(frame_start=1, frame_end=11) == {'FINISHED'}
    for a in arms:
        assert a.animation_data.action is not None
        bpy.context.scene.frame_set(6)
        assert np.linalg.norm(tail_world(a, "B2") - rigs.f64(goal.matrix_world.translation)) <= 1e-5


def test_key_reduction_stays_within_the_error():
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal(frames=(1, 31, 61))
    add_target(obj, "B2", goal)
    full = pinvik.api.bake(obj, 1, 61)
    reference = []
    for f in range(1, 62):
        bpy.context.scene.frame_set(f)
        reference.append(tail_world(obj, "B2"))
    obj.animation_data.action = None
    reduced = pinvik.api.bake(obj, 1, 61, max_error=1e-2)
    assert 2 <= len(reduced.keyed_frames) < len(full.keyed_frames) // 2
    assert {k.interpolation for fc in _fcurves(obj) for k in fc.keyframe_points} == {'LINEAR'}  # what the
    # error bound assumes
    worst = 0.0
    for f in range(1, 62):
        bpy.context.scene.frame_set(f)
        worst = max(worst, np.linalg.norm(tail_world(obj, "B2") - reference[f - 1]))
    assert worst <= 1e-2 + 1e-5
    with pytest.raises(PinvikError, match="max_error"):
        pinvik.api.bake(obj, 1, 21, max_error=0)


def test_rotation_mode_of_the_keys_can_be_chosen():
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    add_target(obj, "B2", goal)
    pinvik.api.bake(obj, 1, 21, rotation_mode='ZXY')
    assert all(pb.rotation_mode == 'ZXY' for pb in obj.pose.bones)
    paths = {fc.data_path for fc in _fcurves(obj)}
    assert paths == {f'pose.bones["B{i}"].rotation_euler' for i in range(3)}
    bpy.context.scene.frame_set(11)
    assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.matrix_world.translation)) <= 1e-5
    with pytest.raises(PinvikError, match="rotation_mode"):
        pinvik.api.bake(obj, 1, 21, rotation_mode='XXY')


def test_bake_can_remove_the_baked_constraints():
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    obj.pose.bones["B2"].constraints.new('IK').target = goal
    obj.pose.bones["B1"].constraints.new('COPY_SCALE')
    obj.pose.bones["B2"].constraints.new('LIMIT_SCALE')  # beside the baked IK on the same bone: kept
    pinvik.api.bake(obj, 1, 21, source="constraints", after="remove")
    assert [(pb.name, c.type) for pb in obj.pose.bones for c in pb.constraints] == [
        ("B1", 'COPY_SCALE'), ("B2", 'LIMIT_SCALE')]


def test_several_armatures_in_one_pass_equal_separate_bakes():
    a, b = rigs.chain("ArmA", n=3), rigs.chain("ArmB", n=3)
    goal = animated_goal()
    for arm in (a, b):
        add_target(arm, "B2", goal)
    reports = pinvik.api.bake([a, b], 1, 21)
    assert [r.armature for r in reports] == ["ArmA", "ArmB"]
    both = [pose_at(a, f) for f in (5, 15)]
    a.animation_data.action = None
    for pb in a.pose.bones:  # start from the rest pose again, as the first bake did
        pb.rotation_quaternion = (1, 0, 0, 0)
    single = pinvik.api.bake(a, 1, 21)
    np.testing.assert_array_equal(single.residuals, reports[0].residuals)
    np.testing.assert_allclose([pose_at(a, f) for f in (5, 15)], both, atol=1e-6)


def test_bake_honours_the_pole_on_every_frame():
    from test_solve import pole_rule_holds
    obj = rigs.chain("Arm", n=3)  # chain 2 below B0: B1 is the chain root
    goal = animated_goal()
    pole = rigs.empty("Pole", (1.5, -1.0, 1.0))
    for f, loc in ((1, (1.5, -1.0, 1.0)), (21, (-1.0, -1.5, 1.2))):
        pole.location = loc
        pole.keyframe_insert("location", frame=f)
    con = obj.pose.bones["B2"].constraints.new('IK')
    con.target, con.pole_target, con.pole_angle, con.chain_count = goal, pole, 0.4, 2
    pinvik.api.bake(obj, 1, 21, source="constraints", after="mute")
    for f in (1, 8, 15, 21):
        bpy.context.scene.frame_set(f)
        pole_rule_holds(obj, "B1", rigs.f64(goal.matrix_world.translation), rigs.f64(pole.matrix_world.translation),
                        0.4)
        assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.matrix_world.translation)) <= 1e-5


@pytest.mark.parametrize("scale,rotation", [('NONE', True), ('ALIGNED', True), ('AVERAGE', False), ('FULL', False)],
                         ids=["none", "aligned", "average-no-rotation", "no-rotation-unevenly-scaled"])
def test_the_pole_turns_a_chain_whose_root_inherits_otherwise(scale, rotation):
    from test_solve import pole_rule_holds
    obj = rigs.chain("Arm", n=3)
    obj.data.bones["B1"].inherit_scale, obj.data.bones["B1"].use_inherit_rotation = scale, rotation
    obj.pose.bones["B0"].scale = (1.4, 0.7, 1.1)  # the chain root's parent scaled unevenly and turned
    obj.pose.bones["B0"].rotation_quaternion = (0.9, 0.3, 0.1, -0.2)
    bpy.context.view_layer.update()
    pb = obj.pose.bones
    head = rigs.f64(pb["B1"].head)  # goals within the scaled chain's reach, keyed on frames 1 and 21
    reach = np.linalg.norm(rigs.f64(pb["B1"].tail) - head) + np.linalg.norm(rigs.f64(pb["B2"].tail - pb["B2"].head))
    goal, pole = rigs.empty("Goal", head), rigs.empty("Pole", (1.5, -1.0, 1.0))
    for f, d in ((1, (0.6, 0.2, 0.5)), (21, (-0.3, 0.5, 0.6))):
        goal.location = head + 0.8 * reach * np.array(d) / np.linalg.norm(d)
        goal.keyframe_insert("location", frame=f)
    con = obj.pose.bones["B2"].constraints.new('IK')
    con.target, con.pole_target, con.pole_angle, con.chain_count = goal, pole, 0.4, 2
    if (scale, rotation) == ('FULL', False):  # B1's frame takes B0's uneven scale without its rotation
        with pytest.raises(PinvikError, match="Bone 'B1' turns in an unevenly scaled frame"):
            pinvik.api.bake(obj, 1, 21, source="constraints", after="mute")
        assert not con.mute  # nothing written, the constraint as it was
        return
    report = pinvik.api.bake(obj, 1, 21, source="constraints", after="mute")
    assert report.residuals.max() <= 1e-5
    for f in (1, 11, 21):
        bpy.context.scene.frame_set(f)
        pole_rule_holds(obj, "B1", rigs.f64(goal.matrix_world.translation), rigs.f64(pole.matrix_world.translation),
                        0.4)
        assert np.linalg.norm(tail_world(obj, "B2") - rigs.f64(goal.matrix_world.translation)) <= 1e-5


def test_a_pole_on_the_second_target_only_is_honoured():
    from test_solve import pole_rule_holds
    obj = rigs.chain("Arm", n=3)
    bpy.ops.object.mode_set(mode='EDIT')
    side = obj.data.edit_bones.new("Side")  # a first target without a pole
    side.head, side.tail, side.parent = (0.0, 0.05, 1.0), (0.8, 0.05, 1.3), obj.data.edit_bones["B0"]
    bpy.ops.object.mode_set(mode='POSE')
    add_target(obj, "Side", rigs.empty("SideGoal", (0.7, 0.4, 1.2)), chain=1)
    goal = animated_goal()
    pole = rigs.empty("Pole", (1.5, -1.0, 1.0))
    add_target(obj, "B2", goal, chain=2, pole=pole, pole_angle=0.4)
    pinvik.api.bake(obj, 1, 21)
    for f in (1, 11, 21):
        bpy.context.scene.frame_set(f)
        pole_rule_holds(obj, "B1", rigs.f64(goal.matrix_world.translation), rigs.f64(pole.matrix_world.translation),
                        0.4)


def test_the_report_says_where_the_time_went():
    """sample + solve + write + other is the bake's own time; a slow progress callback is not in it."""
    import time
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    goal.parent = rigs.empty("Still", (0, 0, 0))  # sampled by a frame sweep, a progress step per frame
    add_target(obj, "B2", goal)
    started = time.perf_counter()
    report = pinvik.api.bake(obj, 1, 21, progress=lambda f: time.sleep(0.01))
    wall = time.perf_counter() - started
    t = report.timings
    assert sorted(t) == ["other", "sample", "solve", "write"] and min(t.values()) >= 0
    assert sum(t.values()) == pytest.approx(report.seconds, abs=1e-9)
    assert report.seconds < wall - 0.2  # 21 sampled frames and a chunk solved, 10 ms asleep each
    assert t["sample"] > 0 and t["solve"] > 0 and t["write"] > 0
    summary = report.summary()
    assert summary["seconds_sample"] == t["sample"] and summary["seconds_write"] == t["write"]


def test_a_pole_that_jumps_sides_shows_as_a_flip_and_a_smooth_bake_has_none():
    obj = rigs.chain("Arm", n=3)
    goal = rigs.empty("Goal", (0.4, 0.3, 2.2))  # still
    pole = rigs.empty("Pole", (1.5, -1.0, 1.0))
    for f, loc in ((1, (1.5, -1.0, 1.0)), (11, (-1.5, 1.0, 1.0))):  # jumps to the other side at frame 11
        pole.location = loc
        pole.keyframe_insert("location", frame=f)
    for fc in pinvik.keyframes.object_fcurves(pole, pole.animation_data.action):
        for k in fc.keyframe_points:
            k.interpolation = 'CONSTANT'
    con = obj.pose.bones["B2"].constraints.new('IK')
    con.target, con.pole_target, con.chain_count = goal, pole, 2
    report = pinvik.api.bake(obj, 1, 21, source="constraints", after="mute")
    assert report.flips and all(frames == [11.0] for frames in report.flips.values())
    assert set(report.flips) <= {"B1", "B2"} and report.summary()["flips"] == len(report.flips)
    smooth = rigs.chain("Smooth", n=3)
    add_target(smooth, "B2", animated_goal())
    assert pinvik.api.bake(smooth, 1, 21).flips == {}


@pytest.mark.parametrize("start", ['POSE', 'PREVIOUS'])
def test_a_stretch_starts_from_the_keyed_scale_on_every_frame(start):
    # A limb stretched out of reach does not keep the stretch once the goal is in reach again. From the
    # keyed pose, as Blender's IK starts, every frame with the same goal is the same pose (from this
    # straight chain both shrink it a little); from the previous frame it comes back to its own length.
    obj = rigs.chain("Arm", n=3)
    obj.pinvik.bake_start = start
    for pb in obj.pose.bones:
        pb.ik_stretch = 0.3
    goal = rigs.empty("Goal", (0.0, 0.0, 4.2))  # beyond the 3 m chain on frames 1-5
    goal.keyframe_insert("location", frame=1)
    goal.keyframe_insert("location", frame=5)
    goal.location = (0.6, 0.4, 2.2)  # in reach from frame 6 on
    goal.keyframe_insert("location", frame=6)
    goal.keyframe_insert("location", frame=30)
    add_target(obj, "B2", goal, chain=3)
    report = pinvik.api.bake(obj, 1, 30)
    assert report.residuals.max() <= 1e-5
    bpy.context.scene.frame_set(3)
    assert max(pb.scale.y for pb in obj.pose.bones) > 1.05  # stretched out of reach
    if start == 'POSE':
        np.testing.assert_array_equal(pose_at(obj, 6), pose_at(obj, 30))
        return
    bpy.context.scene.frame_set(30)
    assert all(abs(pb.scale.y - 1.0) <= 1e-2 for pb in obj.pose.bones), [tuple(pb.scale) for pb in obj.pose.bones]


@pytest.mark.parametrize("threads", [1, 3])
def test_the_solve_uses_as_many_threads_as_blender(monkeypatch, threads):
    """Independent groups go side by side on no more threads than Blender's own count (`blender -t N`,
    or the render's fixed count); Options given are taken as they are."""
    real = pinvik.native.core
    seen = []

    class Spy:
        def __getattr__(self, name):
            return getattr(real, name)

        def SequenceSolver(self, skel, start, targets, opt):
            seen.append(opt.threads)
            return real.SequenceSolver(skel, start, targets, opt)

    monkeypatch.setattr(pinvik.native, "core", Spy())
    render = bpy.context.scene.render
    monkeypatch.setattr(render, "threads_mode", 'FIXED')
    monkeypatch.setattr(render, "threads", threads)
    obj = rigs.chain("Arm", n=3)
    add_target(obj, "B2", animated_goal())
    pinvik.api.bake(obj, 1, 21)
    given = pinvik.api.options_from_settings(obj.pinvik)
    given.threads = 2
    pinvik.api.bake(obj, 1, 21, options=given)
    assert seen == [threads, 2]


@pytest.mark.parametrize("start", ['POSE', 'PREVIOUS'])
def test_from_the_keyed_pose_a_redundant_chain_does_not_drift(start):
    """Three free bones for a point leave the chain's swivel and twists free. Started from the keyed pose,
    as Blender's IK starts, each frame depends only on itself: a goal that loops comes back to the same
    pose on every lap. Started from the previous frame, the free part wanders with the path."""
    obj = rigs.chain("Arm", n=3)
    obj.pinvik.bake_start = start
    goal = rigs.empty("Goal", (1.2, 0.0, 1.8))
    lap, laps = 30, 4
    for f in range(lap * laps + 1):
        a = 2 * np.pi * f / lap
        goal.location = (1.2 * np.cos(a), 1.2 * np.sin(a), 1.8 + 0.3 * np.sin(2 * a))
        goal.keyframe_insert("location", frame=f + 1)
    con = obj.pose.bones["B2"].constraints.new('IK')
    con.target, con.chain_count = goal, 3
    report = pinvik.api.bake(obj, 1, lap * laps + 1, source="constraints", after="mute")
    assert report.residuals.max() <= 1e-5
    names = [pb.name for pb in obj.pose.bones]
    first, last = (rigs.heads_tails(obj, names, [1 + lap * k]) for k in (0, laps))
    gap = np.linalg.norm(last - first, axis=-1).max()
    if start == 'POSE':
        assert gap <= 1e-5
    else:
        assert gap > 0.05  # what the option is for: the frame before carries over


def test_from_the_keyed_pose_each_frame_starts_from_its_rotation_keys():
    """FK keys under the IK: from the keyed pose each baked frame is the solve from that frame's keyed
    rotations, as Blender's IK starts from them (a twin keyed alike, solved frame by frame)."""
    obj, twin = rigs.chain("Arm", n=3), rigs.chain("Twin", n=3)
    goal = animated_goal()
    for o in (obj, twin):
        for f, angle in ((1, 0.0), (21, 1.2)):
            o.pose.bones["B0"].rotation_quaternion = (np.cos(angle / 2), 0.0, np.sin(angle / 2), 0.0)
            o.pose.bones["B0"].keyframe_insert("rotation_quaternion", frame=f)
        add_target(o, "B2", goal)
    unkeyed = {n: twin.pose.bones[n].matrix_basis.copy() for n in ("B1", "B2")}
    pinvik.api.bake(obj, 1, 21)
    for f in (1, 7, 14, 21):
        bpy.context.scene.frame_set(f)  # the twin's keys pose B0, the others as they were
        for n, m in unkeyed.items():
            twin.pose.bones[n].matrix_basis = m
        pinvik.api.solve(twin)
        bpy.context.view_layer.update()
        solved = rigs.pose_matrices(twin)  # before the next frame set puts the twin's keyed B0 back
        np.testing.assert_allclose(pose_at(obj, f), solved, atol=1e-5)
