"""Goals moved only by their own F-curves are sampled from the curves, without frame_set: the matrices
must be Blender's own evaluation, and anything else that could move an object must take the sweep."""
import math

import bpy
import numpy as np
import pytest

import rigs
from pinvik import fcurve_sampling, sampling

FRAMES = np.array([-3.0, 1.0, 2.5, 7.0, 12.25, 20.0, 31.0])  # before, inside (subframes) and after the keys


def empty(name="Goal", mode='XYZ'):
    obj = bpy.data.objects.new(name, None)
    bpy.context.scene.collection.objects.link(obj)
    obj.rotation_mode = mode
    return obj


def key(obj, path, frame, value):
    setattr(obj, path, value)
    obj.keyframe_insert(path, frame=frame)


def blender_matrices(obj, frames):
    out = []
    for f in frames:
        bpy.context.scene.frame_set(int(math.floor(f)), subframe=float(f - math.floor(f)))
        out.append(rigs.f64(obj.matrix_world))
    return np.array(out)


def check_direct(obj):
    scene = bpy.context.scene
    assert fcurve_sampling.direct(obj, scene, sampling._enabled_objects(bpy.context.view_layer))
    got = fcurve_sampling.world_matrices(obj, FRAMES)
    np.testing.assert_allclose(got, blender_matrices(obj, FRAMES), atol=2e-6)


@pytest.mark.parametrize("mode", ['XYZ', 'ZXY', 'YXZ', 'QUATERNION', 'AXIS_ANGLE'])
def test_every_rotation_mode_with_location_scale_and_deltas_matches_blender(mode):
    obj = empty(mode=mode)
    rng = np.random.default_rng(7)
    for frame in (1, 9, 18):
        key(obj, "location", frame, rng.uniform(-2, 2, 3))
        key(obj, "scale", frame, rng.uniform(0.5, 2, 3))
        if mode == 'QUATERNION':
            key(obj, "rotation_quaternion", frame, rng.uniform(-1, 1, 4) * 3)  # not normalised: Blender normalises
        elif mode == 'AXIS_ANGLE':
            key(obj, "rotation_axis_angle", frame, [rng.uniform(-3, 3), *rng.uniform(-1, 1, 3)])
        else:
            key(obj, "rotation_euler", frame, rng.uniform(-3, 3, 3))
    obj.delta_location = (0.1, -0.2, 0.3)
    obj.delta_scale = (1.5, 0.8, 1.1)
    if mode == 'QUATERNION':
        obj.delta_rotation_quaternion = (0.9, 0.1, -0.3, 0.2)
    elif mode != 'AXIS_ANGLE':
        key(obj, "delta_rotation_euler", 5, (0.3, -0.2, 0.5))
        key(obj, "delta_rotation_euler", 25, (-0.4, 0.6, 0.1))
    check_direct(obj)


def test_interpolation_modifiers_and_muted_curves_match_blender():
    obj = empty()
    for frame, x in ((1, 0.0), (6, 2.0), (11, -1.0)):
        key(obj, "location", frame, (x, x * 0.5, -x))
    fcurves = [fc for fc in obj.animation_data.action.fcurves] if hasattr(obj.animation_data.action, "fcurves") \
        else None
    if fcurves is None:
        from pinvik import keyframes
        fcurves = keyframes.object_fcurves(obj, obj.animation_data.action)
    for kp in fcurves[0].keyframe_points:
        kp.interpolation = 'CONSTANT'
    fcurves[1].modifiers.new('CYCLES')
    fcurves[2].mute = True
    obj.location[2] = 4.0  # what a muted curve leaves
    check_direct(obj)


def test_a_curve_without_keys_leaves_its_channel_as_blender_does():
    """Blender skips an F-curve with no keys and no modifiers; one with modifiers, or in a muted group
    (Blender versions differ on what that plays), takes the sweep."""
    from pinvik import keyframes
    obj = empty()
    for frame, x in ((1, 0.0), (11, 2.0)):
        key(obj, "location", frame, (x, x, x))
    curves = keyframes.object_fcurves(obj, obj.animation_data.action)
    curves[1].keyframe_points.clear()
    obj.location[1] = 4.0
    check_direct(obj)
    assert fcurve_sampling.world_matrices(obj, [5.0])[0, 1, 3] == 4.0
    enabled = sampling._enabled_objects(bpy.context.view_layer)
    curves[1].modifiers.new('GENERATOR')
    assert not fcurve_sampling.direct(obj, bpy.context.scene, enabled)
    curves[1].modifiers.remove(curves[1].modifiers[0])
    assert fcurve_sampling.direct(obj, bpy.context.scene, enabled)
    groups = keyframes.channel_fcurves(obj.animation_data.action, obj).groups
    curves[0].group = group = groups.new("Muted")
    group.mute = True
    assert not fcurve_sampling.direct(obj, bpy.context.scene, enabled)


@pytest.mark.parametrize("interpolation", ['BEZIER', 'LINEAR', 'CONSTANT', 'ELASTIC', 'BACK'])
def test_values_read_on_keys_are_what_blender_evaluates_there_bit_for_bit(interpolation):
    """Frames on a key take its value in bulk, the others FCurve.evaluate: both must be Blender's."""
    from pinvik import keyframes
    obj = empty()
    rng = np.random.default_rng(11)
    key_frames = [1.0, 2.0, 3.0, 4.5, 6.0, 7.0, 9.0, 10.0, 10.5, 14.0]  # dense, sparse and on half frames
    for frame in key_frames:
        key(obj, "location", frame, rng.uniform(-2, 2, 3))
    curves = keyframes.object_fcurves(obj, obj.animation_data.action)
    for fc in curves:
        for kp, handle in zip(fc.keyframe_points, ['AUTO_CLAMPED', 'VECTOR', 'FREE', 'AUTO'] * 3):
            kp.interpolation = interpolation
            kp.handle_left_type = kp.handle_right_type = handle
        fc.update()
    frames = [-2.0, 1.0, 1.5, 2.0, 3.0, 4.0, 4.5, 6.0, 7.0, 8.25, 9.0, 10.0, 10.5, 12.0, 14.0, 20.0]
    got = fcurve_sampling._channels(obj, frames)["location"]
    want = np.array([[curves[i].evaluate(f) for i in range(3)] for f in frames])
    assert np.array_equal(got, want)
    assert len(fcurve_sampling._take_keys(curves[0], frames, np.empty(len(frames)))) == 6  # off the keys
    check_direct(obj)


def test_an_object_with_nothing_animated_is_its_matrix():
    obj = empty()
    obj.location = (1, 2, 3)
    obj.rotation_euler = (0.1, 0.2, 0.3)
    check_direct(obj)


def _with_parent(obj):
    obj.parent = empty("Parent")


def _with_constraint(obj):
    obj.constraints.new('COPY_LOCATION').target = empty("Other")


def _with_driver(obj):
    obj.driver_add("location", 0).driver.expression = "frame * 0.1"


def _with_influence(obj):
    obj.animation_data.action_influence = 0.5


def _with_nla(obj):
    track = obj.animation_data.nla_tracks.new()
    track.strips.new("strip", 1, obj.animation_data.action)


def _with_animated_mode(obj):
    obj.keyframe_insert("rotation_mode", frame=1)


def _in_excluded_collection(obj):
    coll = bpy.data.collections.new("Hidden")
    bpy.context.scene.collection.children.link(coll)
    coll.objects.link(obj)
    bpy.context.scene.collection.objects.unlink(obj)
    bpy.context.view_layer.layer_collection.children["Hidden"].exclude = True


@pytest.mark.parametrize("change", [_with_parent, _with_constraint, _with_driver, _with_influence, _with_nla,
                                    _with_animated_mode, _in_excluded_collection])
def test_what_else_can_move_an_object_takes_the_sweep(change):
    obj = empty()
    key(obj, "location", 1, (0, 0, 0))
    key(obj, "location", 10, (1, 1, 1))
    change(obj)
    assert not fcurve_sampling.direct(obj, bpy.context.scene, sampling._enabled_objects(bpy.context.view_layer))


def test_time_remapping_takes_the_sweep():
    obj = empty()
    key(obj, "location", 1, (0, 0, 0))
    bpy.context.scene.render.frame_map_new = 200
    assert not fcurve_sampling.direct(obj, bpy.context.scene, sampling._enabled_objects(bpy.context.view_layer))


def test_degenerate_channels_read_as_blender_reads_them():
    """A zero quaternion (Blender turns it half round X), a zero axis-angle axis and a zero scale: the
    same matrices, finite, as the frame_set evaluation."""
    quat = empty("Quat", 'QUATERNION')
    key(quat, "rotation_quaternion", 1, (0, 0, 0, 0))
    key(quat, "rotation_quaternion", 9, (0, 0, 0, 0))
    axis = empty("Axis", 'AXIS_ANGLE')
    key(axis, "rotation_axis_angle", 1, (1.2, 0, 0, 0))
    flat = empty("Flat")
    key(flat, "scale", 1, (0, 1, 2))
    for obj in (quat, axis, flat):
        check_direct(obj)
        assert np.isfinite(fcurve_sampling.world_matrices(obj, FRAMES)).all()


def test_a_goal_keyed_out_of_range_is_refused_before_anything_is_written():
    import pinvik
    from pinvik.errors import PinvikError
    obj = rigs.chain("Arm", n=3)
    goal = empty()
    key(goal, "location", 1, (0.5, 0.3, 2.0))
    key(goal, "location", 5, (1e30, 0.0, 0.0))
    t = obj.pinvik.targets.add()
    t.bone, t.goal = "B2", goal
    with pytest.raises(PinvikError, match=r"positions\[.*beyond 1e12"):
        pinvik.api.bake(obj, 1, 5)
    assert obj.animation_data is None or obj.animation_data.action is None
