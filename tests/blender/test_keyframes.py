"""addon/keyframes.py inside Blender.

Runs under bpy 4.5 (`.venv/bin/python -m pytest tests/blender/test_keyframes.py`, slotted actions)
and under Debian's Blender 3.4 (`blender -b --factory-startup --python-exit-code 1 --python
tests/blender/run_in_blender34.py -- tests/blender/test_keyframes.py`, legacy actions).
"""
import bpy
import numpy as np
import pytest

from pinvik import compat
from pinvik import keyframes as kf

slotted_only = pytest.mark.skipif(not compat.SLOTTED, reason="slotted actions need Blender 4.4+")
legacy_only = pytest.mark.skipif(compat.SLOTTED, reason="Blender 4.4+ has slotted actions")
both_apis_only = pytest.mark.skipif(not (compat.SLOTTED and compat.ACTION_FCURVES),
                                    reason="only 4.4 and 4.5 have slotted actions and Action.fcurves both")

KEY_FIELDS = ("co", "handle_left", "handle_right", "handle_left_type", "handle_right_type",
              "interpolation", "easing", "type", "back", "amplitude", "period",
              "select_control_point", "select_left_handle", "select_right_handle")


def armature(name="Rig", bones=("Bone",)):
    """An armature object with a chain of bones, linked to the scene."""
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    for i, b in enumerate(bones):
        eb = data.edit_bones.new(b)
        eb.head, eb.tail = (0, 0, i), (0, 0, i + 1)
    bpy.ops.object.mode_set(mode='OBJECT')
    return obj


def all_fcurves(obj):
    """Every F-curve of the object's action, through the API this Blender has."""
    ad = obj.animation_data
    if compat.SLOTTED:
        return list(ad.action.layers[0].strips[0].channelbag(ad.action_slot).fcurves)
    return list(ad.action.fcurves)


def fcurve(obj, path, index):
    return next(fc for fc in all_fcurves(obj) if fc.data_path == path and fc.array_index == index)


def key_state(key):
    return tuple(tuple(v) if f in ("co", "handle_left", "handle_right") else v
                 for f, v in ((f, getattr(key, f)) for f in KEY_FIELDS))


def curve_state(fc):
    """Everything the user can see of an F-curve's keys, to compare bit for bit."""
    return [key_state(k) for k in fc.keyframe_points]


def co_array(fc):
    co = np.empty(2 * len(fc.keyframe_points), np.float32)
    fc.keyframe_points.foreach_get("co", co)
    return co.reshape(-1, 2)


def user_quaternion_keys(obj, bone="Bone", frames=(1, 4, 20, 30, 40)):
    """Keys inserted the way a user does, then hand-edited: every key differs from the defaults."""
    pb = obj.pose.bones[bone]
    rng = np.random.default_rng(7)
    for f in frames:
        q = rng.normal(size=4)
        pb.rotation_quaternion = q / np.linalg.norm(q)
        pb.keyframe_insert("rotation_quaternion", frame=f, group=bone)
    for fc in all_fcurves(obj):
        if fc.data_path.endswith("rotation_quaternion"):
            kp = fc.keyframe_points
            # Keys 4 and 30 border the range re-written below: free handles, which
            # Blender never recomputes. Key 1 and 40 keep automatic handles.
            for k, (dl, dr) in zip((kp[1], kp[3]), ((-1.5, 0.25), (2.0, -0.75))):
                k.handle_left_type = k.handle_right_type = 'FREE'
                k.handle_left = (k.co[0] - 1.25, k.co[1] + dl)
                k.handle_right = (k.co[0] + 0.75, k.co[1] + dr)
            kp[1].interpolation = 'LINEAR'
            kp[3].interpolation = 'BACK'
            kp[3].easing = 'EASE_IN_OUT'
            kp[3].back = 2.5
            kp[0].type = 'BREAKDOWN'
            kp[4].type = 'EXTREME'
            kp[4].interpolation = 'CONSTANT'
            kp[0].select_control_point = False
            fc.update()


def test_rotation_channels_paths_groups_and_escaping():
    assert kf.rotation_channels("Bone", "QUATERNION") == [
        ('pose.bones["Bone"].rotation_quaternion', i, "Bone") for i in range(4)]
    for order in ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"):
        assert kf.rotation_channels("B", order) == [
            ('pose.bones["B"].rotation_euler', i, "B") for i in range(3)]
    assert kf.rotation_channels("B", "AXIS_ANGLE") == [
        ('pose.bones["B"].rotation_axis_angle', i, "B") for i in range(4)]
    with pytest.raises(ValueError, match="rotation_mode"):
        kf.rotation_channels("B", "QUATERNIONS")

    name = 'arm "L" \\ 1'
    obj = armature(bones=(name,))
    chans = kf.rotation_channels(name, "QUATERNION")
    assert chans[0][0] == 'pose.bones["arm \\"L\\" \\\\ 1"].rotation_quaternion'
    assert chans[0][2] == name
    # The escaped path resolves to the bone, and Blender's own keying makes the same path.
    assert tuple(obj.path_resolve(chans[0][0])) == tuple(obj.pose.bones[name].rotation_quaternion)
    obj.pose.bones[name].keyframe_insert("rotation_quaternion", frame=1)
    assert sorted((fc.data_path, fc.array_index) for fc in all_fcurves(obj)) == \
        [(p, i) for p, i, _ in chans]


def test_ensure_action_creates_then_reuses():
    obj = armature()
    assert obj.animation_data is None
    action = kf.ensure_action(obj, name="Baked")
    assert action.name == "Baked" and obj.animation_data.action == action
    if compat.SLOTTED:
        slot = obj.animation_data.action_slot
        assert slot is not None and slot.target_id_type == 'OBJECT'
        assert list(action.slots) == [slot]
    assert kf.ensure_action(obj, name="Other") == action
    assert "Other" not in bpy.data.actions

    keyed = armature("Keyed")
    keyed.pose.bones["Bone"].keyframe_insert("location", frame=1)
    user_action = keyed.animation_data.action
    assert kf.ensure_action(keyed) == user_action
    if compat.SLOTTED:
        assert len(user_action.slots) == 1


def test_write_creates_grouped_curves_with_exact_values():
    obj = armature(bones=("Bone", "Bone.001"))
    action = kf.ensure_action(obj)
    frames = np.array([7.0, 1.0, 3.0, 2.0, 4.5, 6.0])        # unsorted on purpose
    rng = np.random.default_rng(1)
    values = rng.normal(size=(len(frames), 7))
    chans = kf.rotation_channels("Bone", "QUATERNION") + kf.rotation_channels("Bone.001", "XYZ")
    out = kf.write_keys(obj, action, chans, frames, values)

    assert len(out) == 7 and len(all_fcurves(obj)) == 7
    order = np.argsort(frames)
    for c, (fc, (path, index, group)) in enumerate(zip(out, chans)):
        assert (fc.data_path, fc.array_index, fc.group.name) == (path, index, group)
        assert fc == fcurve(obj, path, index)
        co = co_array(fc)
        np.testing.assert_array_equal(co[:, 0], frames[order].astype(np.float32))
        np.testing.assert_array_equal(co[:, 1], values[order, c].astype(np.float32))
        for k in fc.keyframe_points:
            assert (k.handle_left_type, k.handle_right_type) == ('AUTO_CLAMPED', 'AUTO_CLAMPED')
            assert (k.interpolation, k.type, k.easing) == ('BEZIER', 'KEYFRAME', 'AUTO')
            assert k.handle_left[0] < k.co[0] < k.handle_right[0]     # handles were computed
            assert abs(k.back - 1.70158) < 1e-6 and abs(k.period - 4.1) < 1e-6 and abs(k.amplitude - 0.8) < 1e-6
    groups = {fc.group.name: fc.group for fc in out}
    assert [fc.data_path for fc in groups["Bone"].channels] == [chans[0][0]] * 4
    assert [fc.data_path for fc in groups["Bone.001"].channels] == [chans[4][0]] * 3

    # The keys drive the pose: at a key the evaluated property is the keyed value.
    bpy.context.scene.frame_set(3)
    np.testing.assert_allclose(obj.pose.bones["Bone"].rotation_quaternion, values[2, :4], atol=1e-6)
    np.testing.assert_allclose(obj.pose.bones["Bone.001"].rotation_euler, values[2, 4:], atol=1e-6)


def test_interpolation_and_bad_input():
    obj = armature()
    action = kf.ensure_action(obj)
    chans = kf.pose_bone_channels("Bone", "location", 3)
    fcs = kf.write_keys(obj, action, chans, [1, 2, 3], np.zeros((3, 3)), interpolation='LINEAR')
    assert {k.interpolation for fc in fcs for k in fc.keyframe_points} == {'LINEAR'}
    with pytest.raises(ValueError, match="interpolation"):
        kf.write_keys(obj, action, chans, [1], np.zeros((1, 3)), interpolation='LINEARISH')
    with pytest.raises(ValueError, match="shape"):
        kf.write_keys(obj, action, chans, [1, 2], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="distinct"):
        kf.write_keys(obj, action, chans, [1, 2, 2.005], np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        kf.write_keys(obj, action, chans, [1, np.nan], np.zeros((2, 3)))
    assert kf.write_keys(obj, action, chans, [], np.zeros((0, 3))) == []
    assert [len(fc.keyframe_points) for fc in fcs] == [3, 3, 3]


def test_rewrite_replaces_only_the_range_and_keeps_user_keys_exactly():
    obj = armature(bones=("Bone", "Other"))
    pb, other = obj.pose.bones["Bone"], obj.pose.bones["Other"]
    user_quaternion_keys(obj)
    for f in (5, 15, 50):                     # other curves: same bone's location, another bone
        pb.location = (f, -f, 0.5 * f)
        pb.keyframe_insert("location", frame=f)
        other.rotation_quaternion = (1, 0, 0.1 * f, 0)
        other.keyframe_insert("rotation_quaternion", frame=f)
    action = obj.animation_data.action
    assert kf.ensure_action(obj) == action
    chans = kf.rotation_channels("Bone", "QUATERNION")
    rot = {i: fcurve(obj, chans[i][0], i) for i in range(4)}
    before = {i: curve_state(fc) for i, fc in rot.items()}
    others = {(fc.data_path, fc.array_index): curve_state(fc)
              for fc in all_fcurves(obj) if fc.data_path != chans[0][0]}
    assert len(others) == 7

    frames = np.arange(10.0, 26.0)                                   # covers the user key at 20
    values = np.random.default_rng(2).normal(size=(len(frames), 4))
    out = kf.write_keys(obj, action, chans, frames, values)
    assert [out[i] for i in range(4)] == [rot[i] for i in range(4)]  # the same curves, no new ones
    assert len(all_fcurves(obj)) == 11

    for i, fc in rot.items():
        after = curve_state(fc)
        kept = [s for s in before[i] if not 10 <= s[0][0] <= 25]
        assert len(kept) == 4
        assert [s for s in after if not 10 <= s[0][0] <= 25] == kept     # bit for bit
        co = co_array(fc)
        assert len(co) == 4 + len(frames)
        assert np.all(np.diff(co[:, 0]) > 0)
        inside = (co[:, 0] >= 10) & (co[:, 0] <= 25)
        np.testing.assert_array_equal(co[inside, 0], frames.astype(np.float32))
        np.testing.assert_array_equal(co[inside, 1], values[:, i].astype(np.float32))
    for fc in all_fcurves(obj):
        if fc.data_path != chans[0][0]:
            assert curve_state(fc) == others[(fc.data_path, fc.array_index)]

    # A second, narrower write over the first: only its own range changes.
    baked = {i: co_array(fc) for i, fc in rot.items()}
    sub = np.array([12.0, 12.5, 13.0])
    sub_values = np.full((3, 4), 0.25)
    kf.write_keys(obj, action, chans, sub, sub_values, interpolation='LINEAR')
    for i, fc in rot.items():
        co = co_array(fc)
        old = baked[i]
        keep = (old[:, 0] < 12) | (old[:, 0] > 13)
        np.testing.assert_array_equal(co[(co[:, 0] < 12) | (co[:, 0] > 13)], old[keep])
        np.testing.assert_array_equal(co[(co[:, 0] >= 12) & (co[:, 0] <= 13)],
                                      np.column_stack([sub, sub_values[:, i]]).astype(np.float32))
        assert [k.interpolation for k in fc.keyframe_points if 12 <= k.co[0] <= 13] == ['LINEAR'] * 3
        assert [s for s in curve_state(fc) if not 10 <= s[0][0] <= 25] == \
            [s for s in before[i] if not 10 <= s[0][0] <= 25]


def test_range_is_closed_and_rebake_of_everything_clears():
    obj = armature()
    action = kf.ensure_action(obj)
    chans = kf.pose_bone_channels("Bone", "location", 1)
    # Keys within FRAME_EPS (0.01) of the ends count as inside (4.995, 10.005); 4.98 and 10.02 do
    # not. (Keys exactly at the ends would not show a bug on 4.5: its fcurve.update() merges
    # keys less than 0.01 apart, 3.4's does not.)
    old = np.array([0.0, 4.98, 4.995, 10.005, 10.02, 20.0], np.float32)
    fc = kf.write_keys(obj, action, chans, [0.0], [[1.0]])[0]
    fc.keyframe_points.add(len(old) - 1)
    fc.keyframe_points.foreach_set("co", np.column_stack([old, np.ones(6)]).astype(np.float32).ravel())
    fc.update()
    assert len(fc.keyframe_points) == 6
    kf.write_keys(obj, action, chans, [5.0, 7.0, 10.0], np.full((3, 1), 2.0))
    np.testing.assert_array_equal(co_array(fc), np.array(
        [[0, 1], [4.98, 1], [5, 2], [7, 2], [10, 2], [10.02, 1], [20, 1]], np.float32))
    kf.write_keys(obj, action, chans, np.arange(0.0, 21.0), np.full((21, 1), 3.0))
    np.testing.assert_array_equal(co_array(fc), np.column_stack([np.arange(21), np.full(21, 3)]))


@slotted_only
def test_slotted_curves_live_in_the_objects_channelbag():
    obj = armature()
    action = kf.ensure_action(obj)
    slot = obj.animation_data.action_slot
    chans = kf.rotation_channels("Bone", "AXIS_ANGLE")
    out = kf.write_keys(obj, action, chans, [1, 2], np.ones((2, 4)))
    bag = action.layers[0].strips[0].channelbag(slot)
    assert bag is not None and len(action.layers) == 1 and len(action.layers[0].strips) == 1
    assert [bag.fcurves.find(p, index=i) for p, i, _ in chans] == out
    assert [g.name for g in bag.groups] == ["Bone"]
    assert isinstance(kf.channel_fcurves(action, obj), kf.SlottedChannels)

    # A second object on the same action gets its own slot; its keys stay out of the first's bag.
    obj2 = armature("Rig2")
    obj2.animation_data_create()
    obj2.animation_data.action = action
    assert kf.ensure_action(obj2) == action
    slot2 = obj2.animation_data.action_slot
    assert slot2 is not None and slot2 != slot
    kf.write_keys(obj2, action, kf.pose_bone_channels("Bone", "scale", 3), [1], np.ones((1, 3)))
    assert len(bag.fcurves) == 4
    assert len(action.layers[0].strips[0].channelbag(slot2).fcurves) == 3

    with pytest.raises(ValueError, match="ensure_action"):
        kf.channel_fcurves(bpy.data.actions.new("Unused"), obj)
    with pytest.raises(ValueError, match="api"):
        kf.channel_fcurves(action, obj, api="layered")


@both_apis_only
def test_forced_legacy_path_matches_slotted_path():
    def describe(obj):
        return sorted((fc.data_path, fc.array_index, fc.group.name, co_array(fc).tobytes())
                      for fc in all_fcurves(obj))

    frames = np.arange(1.0, 31.0)
    values = np.random.default_rng(3).normal(size=(30, 7))
    chans = kf.rotation_channels("Bone", "QUATERNION") + kf.pose_bone_channels("Bone", "location", 3)
    results = []
    for api in ("legacy", "slotted"):
        obj = armature("Rig_" + api)
        user_quaternion_keys(obj)
        action = kf.ensure_action(obj)
        assert isinstance(kf.channel_fcurves(action, obj, api=api),
                          kf.LegacyChannels if api == "legacy" else kf.SlottedChannels)
        kf.write_keys(obj, action, chans, frames[:20], values[:20], api=api)
        kf.write_keys(obj, action, chans, frames[10:], values[10:], api=api)
        # The legacy API wrote into the object's slot's channelbag too (the first slot).
        assert len(all_fcurves(obj)) == 7
        results.append(describe(obj))
    assert results[0] == results[1]


@pytest.mark.skipif(compat.ACTION_FCURVES, reason="Action.fcurves exists up to 4.5")
def test_legacy_path_is_refused_where_action_fcurves_is_gone():
    obj = armature()
    action = kf.ensure_action(obj)
    assert "fcurves" not in bpy.types.Action.bl_rna.properties
    with pytest.raises(ValueError, match="Action.fcurves is gone"):
        kf.channel_fcurves(action, obj, api="legacy")
    assert isinstance(kf.channel_fcurves(action, obj), kf.SlottedChannels)


@legacy_only
def test_legacy_blender_uses_action_fcurves():
    obj = armature()
    action = kf.ensure_action(obj)
    assert isinstance(kf.channel_fcurves(action, obj), kf.LegacyChannels)
    out = kf.write_keys(obj, action, kf.rotation_channels("Bone", "ZXY"), [1, 2], np.ones((2, 3)))
    assert list(action.fcurves) == out and [g.name for g in action.groups] == ["Bone"]
    with pytest.raises(ValueError, match="4.4"):
        kf.channel_fcurves(action, obj, api="slotted")
