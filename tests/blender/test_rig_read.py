"""Reading armatures: native FK of the read rig reproduces Blender's PoseBone.matrix."""
import bpy
import numpy as np
import pytest

import rigs
from pinvik import rig_model, rig_read
from pinvik.errors import PinvikError

ROTATION_MODES = ('QUATERNION', 'XYZ', 'ZXY', 'YZX', 'AXIS_ANGLE')


def native_fk(obj):
    rig = rig_read.read_rig(obj)
    return rig, rig_model.build_skeleton(rig).fk(rig.basis)


def test_fk_matches_blender_on_metarig():
    obj = rigs.metarig()
    rng = np.random.default_rng(3)
    rigs.random_pose(obj, rng, location=0.05)
    rig, pose = native_fk(obj)
    assert len(rig.names) == 159
    np.testing.assert_allclose(pose, rigs.pose_matrices(obj), atol=1e-5)


def test_fk_matches_blender_with_mixed_rotation_modes():
    obj = rigs.metarig()
    for i, pb in enumerate(obj.pose.bones):
        pb.rotation_mode = ROTATION_MODES[i % len(ROTATION_MODES)]
    rigs.random_pose(obj, np.random.default_rng(4), angle=1.2)
    _, pose = native_fk(obj)
    np.testing.assert_allclose(pose, rigs.pose_matrices(obj), atol=1e-5)


def test_ik_settings_are_read():
    obj = rigs.chain(n=3)
    pb = obj.pose.bones["B1"]
    pb.lock_ik_y, pb.use_ik_limit_x, pb.ik_min_x, pb.ik_max_x = True, True, -0.5, 0.25
    pb.ik_stiffness_z, pb.ik_stretch = 0.3, 0.1
    skel = rig_model.build_skeleton(rig_read.read_rig(obj))
    ik = skel.get_ik(1)
    assert ik["lock"] == (False, True, False) and ik["use_limit"] == (True, False, False)
    assert ik["min"][0] == pytest.approx(-0.5) and ik["max"][0] == pytest.approx(0.25)
    assert ik["stiffness"][2] == pytest.approx(0.3) and ik["stretch"] == pytest.approx(0.1)
    assert skel.get_ik(0)["lock"] == (False, False, False)


MODES = ['FULL', 'FIX_SHEAR', 'ALIGNED', 'AVERAGE', 'NONE', 'NONE_LEGACY']


def _scaled_random_pose(obj, rng):
    """Random rotations, locations and non-unit, non-uniform scales on every bone."""
    rigs.random_pose(obj, rng, angle=0.8, location=0.3)
    for pb in obj.pose.bones:
        pb.scale = rng.uniform(0.5, 1.8, 3)
    bpy.context.view_layer.update()


def test_fk_composes_every_inheritance_mode_as_blender_does():
    obj = rigs.chain(n=8)
    rng = np.random.default_rng(41)
    bpy.ops.object.mode_set(mode='EDIT')
    for i, eb in enumerate(obj.data.edit_bones):  # most off their parent's tail: their location applies
        if i and i != 5:
            eb.use_connect = False
            eb.head.x += 0.1
    bpy.ops.object.mode_set(mode='POSE')
    for i, b in enumerate(obj.data.bones):  # every mode, with and without rotation and local location
        b.inherit_scale = MODES[i % 6]
        b.use_inherit_rotation = i % 3 != 2
        b.use_local_location = i % 4 != 3
    for trial in range(6):
        _scaled_random_pose(obj, rng)
        rig = rig_read.read_rig(obj)
        assert rig.inherit["B2"] == (False, 'ALIGNED', True)
        skel = rig_model.build_skeleton(rig)
        np.testing.assert_allclose(skel.fk(rig.basis), rigs.pose_matrices(obj), atol=1e-5)
        # and back: the basis of each bone from Blender's pose, as it inherits
        back = rig_model.basis_from_pose(rig, rigs.pose_matrices(obj), range(len(rig.names)))
        np.testing.assert_allclose(back, rig.basis, atol=1e-4)


def test_edit_mode_and_non_armature_are_refused():
    obj = rigs.chain(n=2)
    bpy.ops.object.mode_set(mode='EDIT')
    with pytest.raises(PinvikError, match="Edit Mode"):
        rig_read.read_rig(obj)
    bpy.ops.object.mode_set(mode='POSE')
    with pytest.raises(PinvikError, match="not an armature"):
        rig_read.read_rig(rigs.empty("E", (0, 0, 0)))
