"""Builds the bundled demo scene inside Blender (no binary blobs): the body of tools/demo_sequence.py as an
armature, goal empties with a walk-like foot path and reaching hands, and PinvIK targets for them.

    blender -b --factory-startup --python tools/demo_scene.py -- out/demo_scene.blend [frames]
"""
import math
import os
import sys

import bpy
from mathutils import Matrix, Vector

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import demo_sequence  # noqa: E402  (the rig and goal paths, in numpy)


def build(path, frames):
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    names, parents, rest, lengths = demo_sequence.build_rig()
    data = bpy.data.armatures.new("Body")
    rig = bpy.data.objects.new("Body", data)
    bpy.context.scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode='EDIT')
    for i, name in enumerate(names):
        eb = data.edit_bones.new(name)
        eb.head, eb.tail = Vector(rest[i][:3, 3]), Vector(rest[i][:3, 3] + rest[i][:3, 1] * lengths[i])
        eb.align_roll(Vector(rest[i][:3, 2]))
        if parents[i] >= 0:
            eb.parent = data.edit_bones[names[parents[i]]]
            eb.use_connect = (eb.parent.tail - eb.head).length < 1e-6
    bpy.ops.object.mode_set(mode='POSE')
    for knee in ("shin.L", "shin.R"):
        pb = rig.pose.bones[knee]
        pb.lock_ik_y = pb.lock_ik_z = True
        pb.use_ik_limit_x, pb.ik_min_x, pb.ik_max_x = True, 0.0, 2.6
    for elbow in ("forearm.L", "forearm.R"):
        rig.pose.bones[elbow].lock_ik_y = True
        rig.pose.bones[elbow].ik_stiffness_z = 0.5

    goals = demo_sequence.goal_paths(frames)  # (frames, 5, 3)
    effectors = [("shin.L", 2), ("shin.R", 2), ("forearm.L", 2), ("forearm.R", 2), ("head", 3)]
    for k, (bone, chain) in enumerate(effectors):
        empty = bpy.data.objects.new(f"goal.{bone}", None)
        empty.empty_display_type, empty.empty_display_size = 'SPHERE', 0.04
        bpy.context.scene.collection.objects.link(empty)
        for f in range(0, frames, 5):  # a key every 5 frames; Blender interpolates between them
            empty.location = goals[f, k]
            empty.keyframe_insert("location", frame=f + 1)
        t = rig.pinvik.targets.add()
        t.bone, t.goal, t.chain_count = bone, empty, chain
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, frames
    rig.matrix_world = Matrix.Rotation(math.radians(0.0), 4, 'Z')
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(path))
    print(f"demo_scene: wrote {path} ({len(names)} bones, {len(effectors)} targets, {frames} frames)")


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    build(args[0] if args else "out/demo_scene.blend", int(args[1]) if len(args) > 1 else 1000)
