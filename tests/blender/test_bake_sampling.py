"""Bake sampling evaluates only what the goals need, and the goals stay exact whatever they depend on."""
import bpy
import numpy as np
from mathutils import Matrix
import pytest

import pinvik
import rigs
from pinvik.errors import PinvikError
from test_bake import animated_goal, pose_at
from test_solve import add_target, tail_world

FRAMES = (1, 6, 11, 16, 21)


def deformed_mesh(arm):
    """The factory cube, deformed by `arm` (what a character mesh is to its rig)."""
    cube = bpy.data.objects["Cube"]
    cube.modifiers.new("Armature", 'ARMATURE').object = arm
    return cube


def needs_sweep(goal):
    """`goal` under a still parent at the origin: the same motion, but no longer sampled from its own
    F-curves (fcurve_sampling), so the bake sweeps the frames (what the tests below are about)."""
    goal.parent = rigs.empty(goal.name + "Parent", (0, 0, 0))
    return goal


def reaches_goal_in_world(obj, bone, goal, frames=FRAMES):
    for f in frames:
        bpy.context.scene.frame_set(f)
        assert np.linalg.norm(tail_world(obj, bone) - rigs.f64(goal.matrix_world.translation)) <= 1e-5, f


def visibility_while_sampling(steps, objects):
    next(steps)
    seen = [o.hide_viewport for o in objects]
    for _ in steps:
        pass
    return seen


def test_the_armature_and_what_follows_it_are_hidden_while_sampling_and_shown_after():
    obj = rigs.chain("Arm", n=3)
    goal = needs_sweep(animated_goal())
    add_target(obj, "B2", goal)
    cube = deformed_mesh(obj)
    child = rigs.empty("Child", (0, 0, 0))
    child.parent = obj
    hidden_before = rigs.empty("Hidden", (0, 0, 0))
    hidden_before.parent = obj
    hidden_before.hide_viewport = True
    long = pinvik.sampling.DEPENDENTS_FROM_FRAMES
    seen = visibility_while_sampling(pinvik.bake.bake_steps(obj, 1, long), [obj, cube, child, goal])
    assert seen == [True, True, True, False]
    assert [o.hide_viewport for o in (obj, cube, child, goal, hidden_before)] == [False] * 4 + [True]
    reaches_goal_in_world(obj, "B2", goal)
    # A short bake leaves them visible: showing a subdivided mesh again costs more than it saves. (Its
    # keys go first: keyed chain bones, each frame's start, would keep the armature evaluated.)
    obj.animation_data_clear()
    seen = visibility_while_sampling(pinvik.bake.bake_steps(obj, 1, long - 1), [obj, cube, child, goal])
    assert seen == [True, False, False, False]


def test_selection_comes_back_after_sampling():
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    add_target(obj, "B2", goal)
    cube = deformed_mesh(obj)
    for o in (obj, cube, goal):
        o.select_set(True)
    pinvik.api.bake(obj, 1, pinvik.sampling.DEPENDENTS_FROM_FRAMES)  # both hidden while sampling
    assert obj.select_get() and cube.select_get() and goal.select_get()
    assert bpy.context.view_layer.objects.active == obj


def test_an_error_while_sampling_restores_everything_and_writes_nothing():
    obj = rigs.chain("Arm", n=3)
    add_target(obj, "B2", needs_sweep(animated_goal()))
    cube = deformed_mesh(obj)
    obj.select_set(True)
    seen = []

    def progress(fraction):
        seen.append(obj.hide_viewport and cube.hide_viewport)
        if fraction > 0.5:
            raise RuntimeError("stop")
    kept = None
    try:
        pinvik.api.bake(obj, 1, pinvik.sampling.DEPENDENTS_FROM_FRAMES, progress=progress)
    except RuntimeError as exc:
        kept = exc  # its traceback keeps the bake's frames alive: the restore must not wait for them to go
    assert str(kept) == "stop"
    assert seen[0] and not obj.hide_viewport and not cube.hide_viewport and obj.select_get()
    assert obj.animation_data is None or obj.animation_data.action is None
    assert bpy.context.scene.frame_current == 1


def test_visibility_comes_back_on_cancel_and_on_error():
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    add_target(obj, "B2", goal)
    cube = deformed_mesh(obj)
    with pytest.raises(PinvikError, match="cancelled"):
        pinvik.api.bake(obj, 1, 21, should_cancel=lambda: True)
    assert not obj.hide_viewport and not cube.hide_viewport
    goal.keyframe_insert("scale", frame=1)
    goal.scale = (0, 0, 0)  # a singular goal matrix is fine, a NaN one is refused after sampling
    goal.location = (float("nan"), 0, 0)
    goal.keyframe_insert("location", frame=11)
    with pytest.raises(PinvikError, match="non-finite"):
        pinvik.api.bake(obj, 1, 21)
    assert not obj.hide_viewport and not cube.hide_viewport


def test_a_moving_armature_is_sampled_on_every_frame():
    obj = rigs.chain("Arm", n=3)
    for f, loc in ((1, (0, 0, 0)), (21, (0.8, -0.6, 0.4))):
        obj.location = loc
        obj.keyframe_insert("location", frame=f)
    goal = animated_goal()
    add_target(obj, "B2", goal)
    seen = visibility_while_sampling(pinvik.bake.bake_steps(obj, 1, 21), [obj])
    assert seen == [False]
    reaches_goal_in_world(obj, "B2", goal)


def test_a_parented_armature_is_sampled_on_every_frame():
    carrier = animated_goal("Carrier")
    obj = rigs.chain("Arm", n=3)
    obj.parent = carrier
    goal = animated_goal("Goal", frames=(21, 11, 1))
    add_target(obj, "B2", goal)
    pinvik.api.bake(obj, 1, 21)
    reaches_goal_in_world(obj, "B2", goal)


def test_a_goal_parented_to_a_bone_outside_the_chain_follows_that_bone():
    obj = rigs.chain("Arm", n=4)
    root = obj.pose.bones["B0"]
    for f, angle in ((1, 0.0), (21, 0.5)):  # the user's animation of a bone the bake does not touch
        root.rotation_quaternion = (np.cos(angle / 2), np.sin(angle / 2), 0, 0)
        root.keyframe_insert("rotation_quaternion", frame=f)
    goal = rigs.empty("Goal", (0.6, 1.4, 0.3))  # in B0's tail frame: beside B2's head, within reach
    goal.parent, goal.parent_type, goal.parent_bone = obj, 'BONE', "B0"
    add_target(obj, "B3", goal, chain=2)
    report = pinvik.api.bake(obj, 1, 21)
    assert report.bones == ["B2", "B3"]  # the animated B0 keeps the user's keys
    root_keys = [fc for fc in pinvik.keyframes.channel_fcurves(obj.animation_data.action, obj).fcurves
                 if fc.data_path == 'pose.bones["B0"].rotation_quaternion']
    np.testing.assert_allclose([tuple(k.co) for k in root_keys[1].keyframe_points], [(1, 0), (21, np.sin(0.25))],
                               atol=1e-7)
    reaches_goal_in_world(obj, "B3", goal)


def test_bones_above_the_chain_moved_by_a_constraint_are_followed():
    obj = rigs.chain("Arm", n=4)
    driver = animated_goal("Driver")  # B0 copies its rotation: up along Z, tilting by 0.6 over the range
    for f, angle in ((1, 0.0), (21, 0.6)):
        driver.rotation_euler = (np.pi / 2 + angle, 0.0, 0.0)
        driver.keyframe_insert("rotation_euler", frame=f)
    obj.pose.bones["B0"].constraints.new('COPY_ROTATION').target = driver
    goal = rigs.empty("Goal", (0.3, -0.4, 2.6))
    add_target(obj, "B3", goal, chain=2)
    pinvik.api.bake(obj, 1, 21)
    reaches_goal_in_world(obj, "B3", goal)


def test_a_goal_parented_to_a_bone_pulls_the_hidden_armature_in():
    obj = rigs.chain("Arm", n=4)  # no keys: the armature is hidden while sampling
    obj.rotation_euler = (0.3, 0.0, 0.2)  # the bone's frame is not the world's
    goal = rigs.empty("Goal", (0.0, 0.0, 0.0))
    goal.parent, goal.parent_type, goal.parent_bone = obj, 'BONE', "B1"
    for f, loc in ((1, (0.5, 0.6, 0.2)), (21, (-0.4, 1.1, 0.3))):  # in B1's tail frame, beside B2's head
        goal.location = loc
        goal.keyframe_insert("location", frame=f)
    add_target(obj, "B3", goal, chain=2)
    seen = visibility_while_sampling(pinvik.bake.bake_steps(obj, 1, 21), [obj])
    assert seen == [True]
    reaches_goal_in_world(obj, "B3", goal)


def test_an_ik_chain_of_another_limb_is_followed():
    obj = rigs.chain("Arm", n=3)
    bpy.ops.object.mode_set(mode='EDIT')
    side = obj.data.edit_bones.new("Side")  # a second limb off B0, with Blender's own IK on it
    side.head, side.tail, side.parent = (0.0, 0.05, 1.0), (0.8, 0.05, 1.3), obj.data.edit_bones["B0"]
    bpy.ops.object.mode_set(mode='POSE')
    lure = animated_goal("Lure", frames=(21, 11, 1))
    ik = obj.pose.bones["Side"].constraints.new('IK')
    ik.target, ik.chain_count = lure, 2  # turns B0, above the baked chain, every frame
    goal = animated_goal()
    add_target(obj, "B2", goal, chain=2)
    pinvik.api.bake(obj, 1, 21)
    reaches_goal_in_world(obj, "B2", goal)


def test_a_goal_with_animated_viewport_visibility_is_named():
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    for f, hidden in ((1, False), (11, True)):
        goal.hide_viewport = hidden
        goal.keyframe_insert("hide_viewport", frame=f)
    add_target(obj, "B2", goal)
    with pytest.raises(PinvikError, match="'Goal' cannot be sampled: its Disable in Viewports is animated"):
        pinvik.api.bake(obj, 1, 21)
    assert obj.animation_data is None or obj.animation_data.action is None


def test_a_goal_bone_of_the_same_armature_keeps_it_evaluated():
    obj = rigs.chain("Arm", n=4)
    bpy.ops.object.mode_set(mode='EDIT')
    obj.data.edit_bones["B3"].parent = None  # a free control bone
    bpy.ops.object.mode_set(mode='POSE')
    ctrl = obj.pose.bones["B3"]
    for f, loc in ((1, (0.3, -1.0, 0.2)), (21, (-0.5, -1.2, 0.4))):  # within reach of B0-B2
        ctrl.location = loc
        ctrl.keyframe_insert("location", frame=f)
    t = add_target(obj, "B2", obj, chain=3)
    t.goal_bone = "B3"
    seen = visibility_while_sampling(pinvik.bake.bake_steps(obj, 1, 21), [obj])
    assert seen == [False]
    for f in FRAMES:
        bpy.context.scene.frame_set(f)
        head = rigs.f64(obj.matrix_world @ obj.pose.bones["B3"].head)
        assert np.linalg.norm(tail_world(obj, "B2") - head) <= 1e-5, f


def test_a_goal_hidden_by_the_user_is_sampled_and_stays_hidden():
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    goal.hide_viewport = True
    add_target(obj, "B2", goal)
    pinvik.api.bake(obj, 1, 21)
    assert goal.hide_viewport and not obj.hide_viewport
    goal.hide_viewport = False
    reaches_goal_in_world(obj, "B2", goal)


def test_a_goal_in_an_excluded_collection_is_named_unless_a_constraint_pulls_it_in():
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    hidden = bpy.data.collections.new("Hidden")
    bpy.context.scene.collection.children.link(hidden)
    bpy.context.scene.collection.objects.unlink(goal)
    hidden.objects.link(goal)
    bpy.context.view_layer.layer_collection.children["Hidden"].exclude = True
    add_target(obj, "B2", goal)
    with pytest.raises(PinvikError, match="'Goal' cannot be sampled: it is in a collection that is excluded"):
        pinvik.api.bake(obj, 1, 21)
    assert obj.animation_data is None or obj.animation_data.action is None
    obj.pinvik.targets.clear()
    con = obj.pose.bones["B2"].constraints.new('IK')  # Blender evaluates a constraint's target
    con.target = goal
    seen = visibility_while_sampling(pinvik.bake.bake_steps(obj, 1, 21, source="constraints", after="mute"),
                                     [obj])
    assert seen == [False]  # the armature pulls the goal in, so it stays evaluated
    bpy.context.view_layer.layer_collection.children["Hidden"].exclude = False
    reaches_goal_in_world(obj, "B2", goal)


def test_a_pose_no_chain_can_be_differentiated_on_is_named_by_frame_and_target_and_nothing_is_written():
    """A bone above the second target's chain keyed to a non-uniform scale on frame 11, over a bone that
    inherits no scale: the error names the frame and that target by its bone (the solver's own message
    counts poses from the piece and targets among those acting)."""
    obj = rigs.chain("Arm", n=4)
    obj.data.bones["B3"].inherit_scale = 'NONE'
    root = obj.pose.bones["B0"]
    for f, s in ((1, (1.0, 1.0, 1.0)), (11, (1.0, 2.0, 0.5)), (21, (1.0, 1.0, 1.0))):
        root.scale = s
        root.keyframe_insert("scale", frame=f)
    for fc in pinvik.keyframes.object_fcurves(obj, obj.animation_data.action):
        for kp in fc.keyframe_points:
            kp.interpolation = 'CONSTANT'  # the scale is uneven on frames 11-20 only
    other = rigs.empty("Other", (0.5, 0.5, 0.5))
    add_target(obj, "B0", other, chain=1)
    add_target(obj, "B3", animated_goal(), chain=2)
    action = obj.animation_data.action
    with pytest.raises(PinvikError, match=r"'Arm': frame 11: bone 'B2' turns in a non-uniformly scaled frame "
                                          r"above bones of target 2 \('B3'\)"):
        pinvik.api.bake(obj, 1, 21)
    assert obj.animation_data.action == action and not obj.hide_viewport


def test_a_chain_bone_keyed_to_nan_is_refused_by_name_and_frame_and_nothing_is_written():
    """From the keyed pose, a rotation key of NaN (Blender poses the bone as NaN there) is refused, naming
    the bone and the first frame it reaches, before anything is written (a NaN quaternion read as zero
    had started that frame from a half turn)."""
    obj = rigs.chain("Arm", n=3)
    b1 = obj.pose.bones["B1"]
    for f in (1, 5, 9):
        b1.keyframe_insert("rotation_quaternion", frame=f)
    curve = next(fc for fc in pinvik.keyframes.object_fcurves(obj, obj.animation_data.action)
                 if fc.data_path.endswith("rotation_quaternion") and fc.array_index == 1)
    curve.keyframe_points[1].co[1] = float("nan")
    add_target(obj, "B2", animated_goal(), chain=2)
    action = obj.animation_data.action
    with pytest.raises(PinvikError, match=r"'Arm': bone 'B1' is keyed to a non-finite value at frame 2\b"):
        pinvik.api.bake(obj, 1, 21)
    assert obj.animation_data.action == action and not obj.hide_viewport


def test_a_bone_above_the_chain_scaled_to_zero_is_named_and_nothing_is_written():
    obj = rigs.chain("Arm", n=4)
    root = obj.pose.bones["B0"]
    for f, s in ((1, 1.0), (11, 0.0), (21, 1.0)):
        root.scale = (s, s, s)
        root.keyframe_insert("scale", frame=f)
    add_target(obj, "B3", animated_goal(), chain=2)
    action = obj.animation_data.action
    with pytest.raises(PinvikError, match="'Arm': a bone above the baked chains is scaled to zero"):
        pinvik.api.bake(obj, 1, 21)
    assert obj.animation_data.action == action and not action.use_fake_user and not obj.hide_viewport


def test_a_chain_bone_keyed_to_stretch_is_solved_with_its_length_on_every_frame():
    obj = rigs.chain("Arm", n=3)
    mid = obj.pose.bones["B1"]
    for f, s in ((1, 1.0), (21, 1.3)):  # the user's squash and stretch: B1 grows 30% over the range
        mid.scale = (1.0, s, 1.0)
        mid.keyframe_insert("scale", frame=f)
    goal = animated_goal()
    add_target(obj, "B2", goal)
    report = pinvik.api.bake(obj, 1, 21)
    assert report.converged.all()
    reaches_goal_in_world(obj, "B2", goal)
    scale = [fc for fc in pinvik.keyframes.channel_fcurves(obj.animation_data.action, obj).fcurves
             if fc.data_path == 'pose.bones["B1"].scale']
    assert [tuple(k.co) for k in scale[1].keyframe_points] == [(1.0, 1.0), (21.0, pytest.approx(1.3))]  # the
    # user's keys still drive it: no stretch solved, so no scale keys baked over them


def test_an_armature_disabled_in_the_viewport_starts_from_its_animated_pose_and_stays_disabled():
    goal = animated_goal()
    arms = []
    for name in ("Arm", "Twin"):
        obj = rigs.chain(name, n=3)
        mid = obj.pose.bones["B1"]
        for f, angle in ((1, 0.5), (21, -0.5)):  # FK keys: the bake's first frame starts from them
            mid.rotation_quaternion = (np.cos(angle / 2), 0, 0, np.sin(angle / 2))
            mid.keyframe_insert("rotation_quaternion", frame=f)
        add_target(obj, "B2", goal)
        arms.append(obj)
    obj, twin = arms
    bpy.context.scene.frame_set(21)
    obj.hide_viewport = True  # Blender stops evaluating it: its pose stays at frame 21's
    bpy.context.scene.frame_set(1)
    baked = [pinvik.api.bake(o, 1, 21) for o in (obj, twin)]
    assert obj.hide_viewport
    obj.hide_viewport = False
    for f in (1, 11, 21):
        np.testing.assert_allclose(pose_at(obj, f), pose_at(twin, f), atol=1e-6)
    assert baked[0].converged.all()


def test_a_solved_stretch_is_keyed_on_the_stretchy_bones_only():
    obj = rigs.chain("Arm", n=3)
    obj.pose.bones["B2"].ik_stretch = 0.5  # only B2 may stretch
    goal = rigs.empty("Goal", (0.0, 0.3, 3.6))  # beyond the 3 m chain: only stretch reaches it
    add_target(obj, "B2", goal)
    report = pinvik.api.bake(obj, 1, 3)
    assert report.converged.all()
    paths = {fc.data_path for fc in pinvik.keyframes.channel_fcurves(obj.animation_data.action, obj).fcurves}
    assert 'pose.bones["B2"].scale' in paths and 'pose.bones["B1"].scale' not in paths
    reaches_goal_in_world(obj, "B2", goal, frames=(1, 2, 3))


def test_goals_moved_by_their_own_fcurves_bake_without_a_sweep_as_with_one():
    """The same motion on a goal sampled from its F-curves and on one that needs frame_set: the same keys
    (to Blender's single precision), and the first sets no frame at all (not even to silence the IK and
    put it back: nothing is evaluated meanwhile), so what the armature deforms is never re-evaluated."""
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    add_target(obj, "B2", goal)
    scene = bpy.context.scene
    scene.frame_set(7)
    frames_set = []
    bpy.app.handlers.frame_change_pre.append(lambda scene, *_: frames_set.append(scene.frame_current))
    try:
        pinvik.api.bake(obj, 1, 21)
        assert frames_set == [] and scene.frame_current == 7
        direct = [pose_at(obj, f) for f in FRAMES]
        obj.animation_data.action = None
        for pb in obj.pose.bones:  # the second bake starts where the first did
            pb.matrix_basis = Matrix()
        needs_sweep(goal)
        scene.frame_set(7)
        frames_set.clear()
        pinvik.api.bake(obj, 1, 21)
        assert len(frames_set) == 21 + 2 and scene.frame_current == 7  # the sweep, the first frame, frame 7
    finally:
        bpy.app.handlers.frame_change_pre.clear()
    for f, pose in zip(FRAMES, direct):
        np.testing.assert_allclose(pose_at(obj, f), pose, atol=2e-6)
    reaches_goal_in_world(obj, "B2", goal)


def baked_values(obj):
    curves = pinvik.keyframes.channel_fcurves(obj.animation_data.action, obj).fcurves
    return {(fc.data_path, fc.array_index): np.array([k.co[1] for k in fc.keyframe_points]) for fc in curves}


def test_a_rebake_over_its_own_keys_sweeps_no_frames_and_keys_what_a_sweep_would(monkeypatch):
    """From the keyed pose, a second bake starts every frame from the first bake's keys. Read from the
    armature's F-curves (pose_fcurves), that needs no sweep (the first frame is set to read the rig
    there); it keys what reading the pose by a frame_set sweep keys, and what the first bake keyed (each
    frame starts solved)."""
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    add_target(obj, "B2", goal)
    scene = bpy.context.scene
    scene.frame_set(7)
    first = pinvik.api.bake(obj, 1, 21)
    keys = baked_values(obj)
    frames_set = []
    bpy.app.handlers.frame_change_pre.append(lambda scene, *_: frames_set.append(scene.frame_current))
    try:
        again = pinvik.api.bake(obj, 1, 21)
        assert frames_set == [1, 7] and scene.frame_current == 7  # the first frame and back: no sweep
        direct = baked_values(obj)
        monkeypatch.setattr(pinvik.pose_fcurves, "direct", lambda obj, names: False)
        obj.animation_data.action = bpy.data.actions[first.action]
        frames_set.clear()
        pinvik.api.bake(obj, 1, 21)
        assert len(frames_set) == 21 + 2 and scene.frame_current == 7  # the sweep, the first frame, frame 7
        swept = baked_values(obj)
    finally:
        bpy.app.handlers.frame_change_pre.clear()
    assert first.iterations.sum() > 0 and again.iterations.sum() == 0
    assert keys.keys() == direct.keys() == swept.keys()
    for channel, values in keys.items():
        np.testing.assert_allclose(direct[channel], values, atol=1e-6)
        np.testing.assert_allclose(swept[channel], direct[channel], atol=1e-6)
    reaches_goal_in_world(obj, "B2", goal)


def test_a_chain_keyed_to_turn_starts_from_its_pose_at_the_first_frame_whatever_frame_the_scene_is_on():
    """A chain whose rotations are keyed starts the bake from its keyed pose at the first frame (frames
    set for it), so baking from frame 17 keys exactly what baking from frame 1 does."""
    obj = rigs.chain("Arm", n=3)
    for f, angle in ((1, 0.0), (21, 0.9)):
        for pb in obj.pose.bones:
            pb.rotation_quaternion = Matrix.Rotation(angle, 4, 'X').to_quaternion()
            pb.keyframe_insert("rotation_quaternion", frame=f)
    keyed = obj.animation_data.action
    add_target(obj, "B2", animated_goal())
    values = []
    for start in (1, 17):
        obj.animation_data.action = keyed
        bpy.context.scene.frame_set(start)
        pinvik.api.bake(obj, 1, 21)
        curves = pinvik.keyframes.channel_fcurves(obj.animation_data.action, obj).fcurves
        values.append({(fc.data_path, fc.array_index): [k.co[1] for k in fc.keyframe_points] for fc in curves})
    assert values[0] == values[1]


def test_what_a_keyed_constraint_does_is_read_at_the_first_frame_whatever_frame_the_scene_is_on():
    """An IK the bake does not replace, muted on frame 1 and acting from frame 17 (a key on its mute):
    baking from frame 17 ends as baking from frame 1 does, whatever the IK does on the frame the scene
    happens to be on (here the same refusal, naming the keyed switch)."""
    obj = rigs.chain("Arm", n=3)
    add_target(obj, "B2", animated_goal())
    other = obj.pose.bones["B1"].constraints.new('IK')
    other.target, other.chain_count = rigs.empty("Other", (1.0, 0.0, 1.0)), 1
    for f, mute in ((1, True), (17, False)):
        other.mute = mute
        other.keyframe_insert("mute", frame=f)
    keyed = obj.animation_data.action
    outcomes = []
    for start in (1, 17):
        obj.animation_data.action = keyed
        bpy.context.scene.frame_set(start)
        try:
            pinvik.api.bake(obj, 1, 21)
        except PinvikError as exc:
            outcomes.append(str(exc))
            continue
        curves = pinvik.keyframes.channel_fcurves(obj.animation_data.action, obj).fcurves
        outcomes.append({(fc.data_path, fc.array_index): [k.co[1] for k in fc.keyframe_points] for fc in curves
                         if "constraints" not in fc.data_path})
    assert outcomes[0] == outcomes[1] and "keys switch its constraint 'IK' (mute)" in outcomes[0]


def test_a_goal_keyed_to_nan_on_the_first_frame_is_refused_by_name_and_nothing_changes():
    """A goal sampled from its own F-curves, NaN on the bake's first frame, the scene on another: refused
    naming the goal's non-finite transform, before any key is written, the scene still on its frame."""
    obj = rigs.chain("Arm", n=3)
    goal = animated_goal()
    goal.location = (float("nan"), 0.0, 0.0)
    goal.keyframe_insert("location", frame=1)
    add_target(obj, "B2", goal)
    bpy.context.scene.frame_set(7)
    with pytest.raises(PinvikError, match="non-finite"):
        pinvik.api.bake(obj, 1, 21)
    assert obj.animation_data is None or obj.animation_data.action is None
    assert bpy.context.scene.frame_current == 7
