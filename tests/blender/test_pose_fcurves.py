"""Pose-bone bases read from the armature's own F-curves, without frame_set: they must be Blender's own
matrix_basis, and whatever else can pose a bone must leave them to the sweep."""
import math

import bpy
import numpy as np
import pytest

import rigs
from pinvik import keyframes, pose_fcurves

FRAMES = np.array([-3.0, 1.0, 2.5, 7.0, 12.25, 20.0, 31.0])  # before, inside (subframes) and after the keys
NAMES = ["B0", "B1", "B2"]


def blender_bases(obj, frames, names=NAMES):
    out = []
    for f in frames:
        bpy.context.scene.frame_set(int(math.floor(f)), subframe=float(f - math.floor(f)))
        out.append([rigs.f64(obj.pose.bones[n].matrix_basis) for n in names])
    return np.array(out)


def key(pb, path, frame, value):
    setattr(pb, path, value)
    pb.keyframe_insert(path, frame=frame)


def bone_fcurves(obj, name):
    return [fc for fc in keyframes.object_fcurves(obj, obj.animation_data.action)
            if fc.data_path.startswith(f'pose.bones["{name}"]')]


@pytest.mark.parametrize("mode", ['QUATERNION', 'AXIS_ANGLE', 'XYZ', 'XZY', 'YXZ', 'YZX', 'ZXY', 'ZYX'])
def test_every_rotation_mode_with_location_and_scale_matches_blender(mode):
    obj = rigs.chain("Arm", n=3)
    rng = np.random.default_rng(3)
    for pb in obj.pose.bones:
        pb.rotation_mode = mode
    b0, b1, b2 = (obj.pose.bones[n] for n in NAMES)
    for frame in (1, 9, 18):
        key(b0, "location", frame, rng.uniform(-1, 1, 3))
        key(b1, "scale", frame, rng.uniform(0.5, 2, 3))
        for pb in (b0, b1):
            if mode == 'QUATERNION':
                key(pb, "rotation_quaternion", frame, rng.uniform(-1, 1, 4) * 3)  # Blender normalises
            elif mode == 'AXIS_ANGLE':
                key(pb, "rotation_axis_angle", frame, [rng.uniform(-3, 3), *rng.uniform(-1, 1, 3)])
            else:
                key(pb, "rotation_euler", frame, rng.uniform(-3, 3, 3))
    # Not keyed: what the bone holds now.
    b2.location, b2.scale = (0.1, -0.2, 0.3), (1.5, 0.8, 1.1)
    if mode == 'QUATERNION':
        b2.rotation_quaternion = (0.9, 0.1, -0.3, 0.2)
    elif mode == 'AXIS_ANGLE':
        b2.rotation_axis_angle = (0.7, 0.0, 1.0, 1.0)
    else:
        b2.rotation_euler = (0.3, -0.2, 0.5)
    assert pose_fcurves.direct(obj, NAMES)
    got = pose_fcurves.bases(obj, NAMES, FRAMES)
    np.testing.assert_allclose(got, blender_bases(obj, FRAMES), atol=2e-6)


def test_muted_empty_and_modified_curves_and_degenerate_rotations_read_as_blender_reads_them():
    obj = rigs.chain("Arm", n=3)
    b0, b1, b2 = (obj.pose.bones[n] for n in NAMES)
    for frame, x in ((1, 0.0), (6, 0.8), (11, -0.5)):
        key(b0, "location", frame, (x, x * 0.5, -x))
        key(b1, "rotation_quaternion", frame, (1.0, x, 0.0, 0.0))
    loc = bone_fcurves(obj, "B0")
    loc[0].modifiers.new('CYCLES')
    loc[1].mute = True
    loc[2].keyframe_points.clear()  # an empty curve: Blender skips it
    b0.location = (2.0, 3.0, 4.0)  # what the muted and the empty curve leave
    b2.rotation_quaternion = (0.0, 0.0, 0.0, 0.0)  # Blender reads it as (0, 1, 0, 0)
    got = pose_fcurves.bases(obj, NAMES, FRAMES)
    np.testing.assert_allclose(got, blender_bases(obj, FRAMES), atol=2e-6)
    assert np.allclose(got[0, 2, :3, :3], np.diag([1.0, -1.0, -1.0]))
    b2.rotation_mode = 'AXIS_ANGLE'
    b2.rotation_axis_angle = (1.0, 0.0, 0.0, 0.0)  # no axis: no rotation
    got = pose_fcurves.bases(obj, NAMES, FRAMES)
    np.testing.assert_allclose(got, blender_bases(obj, FRAMES), atol=2e-6)


def _driver(obj):
    obj.pose.bones["B1"].driver_add("location", 0).driver.expression = "frame * 0.01"


def _nla(obj):
    obj.animation_data.nla_tracks.new()


def _constraint(obj):
    obj.pose.bones["B1"].constraints.new('COPY_ROTATION').target = rigs.empty("Other", (1, 0, 0))


def _ik_elsewhere(obj):  # on a bone not read, whose chain turns those read
    obj.pose.bones["B2"].constraints.new('IK').target = rigs.empty("Goal", (1, 1, 0))


def _muted_ik_driven_elsewhere(obj):  # muted now, acting from frame 8 on
    c = obj.pose.bones["B2"].constraints.new('IK')
    c.target, c.mute = rigs.empty("Goal", (1, 1, 0)), True
    c.driver_add("mute").driver.expression = "frame < 8"


def _muted_constraint_keyed(obj):  # on a bone read, muted now, keyed to act on frame 8
    c = obj.pose.bones["B0"].constraints.new('COPY_ROTATION')
    c.target = rigs.empty("Other", (1, 0, 0))
    c.mute = True
    c.keyframe_insert("mute", frame=1)
    c.mute = False
    c.keyframe_insert("mute", frame=8)
    c.mute = True


def _influence(obj):
    obj.animation_data.action_influence = 0.5


def _rotation_mode(obj):
    obj.pose.bones["B1"].keyframe_insert("rotation_mode", frame=1)


def _ik_setting(obj):
    obj.pose.bones["B1"].keyframe_insert("ik_stretch", frame=1)


def _group_muted(obj):  # Blender versions differ on what a muted group plays
    groups = keyframes.channel_fcurves(obj.animation_data.action, obj).groups
    group = groups.get("Muted") or groups.new("Muted")
    for fc in bone_fcurves(obj, "B0"):
        fc.group = group
    group.mute = True


def _empty_curve_with_a_modifier(obj):
    fc = bone_fcurves(obj, "B0")[0]
    fc.keyframe_points.clear()
    fc.modifiers.new('LIMITS')


def _rest_position(obj):
    obj.data.pose_position = 'REST'


def _armature_data_animated(obj):
    obj.data.bones["B1"].use_inherit_rotation = False
    obj.data.keyframe_insert('bones["B1"].use_inherit_rotation', frame=1)


def _time_remapping(obj):
    bpy.context.scene.render.frame_map_new = 200


@pytest.mark.parametrize("change", [_driver, _nla, _constraint, _ik_elsewhere, _muted_ik_driven_elsewhere,
                                    _muted_constraint_keyed, _influence, _rotation_mode, _ik_setting, _group_muted,
                                    _empty_curve_with_a_modifier, _rest_position, _armature_data_animated,
                                    _time_remapping])
def test_what_else_can_pose_a_bone_on_any_frame_takes_the_sweep(change):
    obj = rigs.chain("Arm", n=3)
    key(obj.pose.bones["B0"], "rotation_quaternion", 1, (1.0, 0.2, 0.0, 0.0))
    key(obj.pose.bones["B0"], "rotation_quaternion", 9, (1.0, 0.0, 0.3, 0.0))
    names = ["B0", "B1"]  # B2 is not read
    assert pose_fcurves.direct(obj, names)
    change(obj)
    assert not pose_fcurves.direct(obj, names)


def test_a_driver_or_constraint_on_a_bone_not_read_leaves_the_others_direct():
    obj = rigs.chain("Arm", n=3)
    key(obj.pose.bones["B0"], "rotation_quaternion", 1, (1.0, 0.2, 0.0, 0.0))
    obj.pose.bones["B2"].driver_add("location", 0).driver.expression = "frame * 0.01"
    obj.pose.bones["B2"].constraints.new('COPY_ROTATION').target = rigs.empty("Other", (1, 0, 0))
    obj.pose.bones["B2"]["prop"] = 1.0
    obj.pose.bones["B1"]["prop"] = 1.0
    obj.pose.bones["B1"].keyframe_insert('["prop"]', frame=1)  # a custom property poses nothing
    assert pose_fcurves.direct(obj, ["B0", "B1"])
    assert not pose_fcurves.direct(obj, NAMES)
