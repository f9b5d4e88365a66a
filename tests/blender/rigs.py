"""Scenes the Blender-side tests build: the Rigify human metarig, a small arm, goal empties."""
import addon_utils
import bpy
import numpy as np


def f64(value):
    """A mathutils value as float64 numpy (from 5.0 mathutils buffers are float32, see addon/compat.py)."""
    return np.array(value, dtype=np.float64)


def metarig():
    """The Rigify human metarig (159 bones) in Pose Mode."""
    addon_utils.enable("rigify")
    bpy.ops.object.armature_human_metarig_add()
    obj = bpy.context.object
    bpy.ops.object.mode_set(mode='POSE')
    return obj


def chain(name="Arm", n=3, length=1.0):
    """A connected chain of `n` bones along +Z with a slight bend, in Pose Mode."""
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.mode_set(mode='EDIT')
    parent = None
    for i in range(n):
        eb = data.edit_bones.new(f"B{i}")
        eb.head = (0.0, 0.05 * (i % 2), i * length)
        eb.tail = (0.0, 0.05 * ((i + 1) % 2), (i + 1) * length)
        if parent:
            eb.parent, eb.use_connect = parent, True
        parent = eb
    bpy.ops.object.mode_set(mode='POSE')
    return obj


def empty(name, location):
    e = bpy.data.objects.new(name, None)
    e.location = location
    bpy.context.scene.collection.objects.link(e)
    return e


def random_pose(obj, rng, angle=0.6, location=0.0):
    """Random rotations in every bone's own rotation mode (and optional locations)."""
    for pb in obj.pose.bones:
        q = rng.normal(size=4)
        axis = rng.normal(size=3)
        if pb.rotation_mode == 'QUATERNION':
            pb.rotation_quaternion = q / np.linalg.norm(q)
        elif pb.rotation_mode == 'AXIS_ANGLE':
            pb.rotation_axis_angle = (rng.uniform(-angle, angle), *(axis / np.linalg.norm(axis)))
        else:
            pb.rotation_euler = rng.uniform(-angle, angle, 3)
        if location:
            pb.location = rng.uniform(-location, location, 3)
    bpy.context.view_layer.update()


def pose_matrices(obj):
    return np.array([f64(pb.matrix) for pb in obj.pose.bones])
