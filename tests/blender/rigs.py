"""Scenes the Blender-side tests build: the Rigify human metarig, a small arm, goal empties."""
import addon_utils
import bpy
import numpy as np


def f64(value):
    """A mathutils value as float64 numpy (from 5.0 mathutils buffers are float32, see addon/compat.py)."""
    return np.array(value, dtype=np.float64)


def enable_rigify():
    """Rigify, registered afresh: a factory reset between tests leaves it half registered (its rig
    parameters gone), which generation trips on."""
    addon_utils.disable("rigify", default_set=True)
    addon_utils.enable("rigify", default_set=True)


def metarig():
    """The Rigify human metarig (159 bones) in Pose Mode."""
    enable_rigify()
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


RIGIFY_LIMBS = {  # IK control: (chain root, chain tip (the IK constraints' bone), pole control, switch bone)
    "hand_ik.L": ("upper_arm_ik.L", "MCH-forearm_ik.L", "upper_arm_ik_target.L", "upper_arm_parent.L"),
    "hand_ik.R": ("upper_arm_ik.R", "MCH-forearm_ik.R", "upper_arm_ik_target.R", "upper_arm_parent.R"),
    "foot_ik.L": ("thigh_ik.L", "MCH-shin_ik.L", "thigh_ik_target.L", "thigh_parent.L"),
    "foot_ik.R": ("thigh_ik.R", "MCH-shin_ik.R", "thigh_ik_target.R", "thigh_parent.R"),
}
_GENERATED = {}


def rigify_rig():
    """The rig Rigify generates from its human metarig (706 bones, drivers, two IK constraints per limb
    switched by a driver), in Object Mode, its metarig deleted. Generated once per Blender process and
    saved; later calls open that file (seconds saved per test)."""
    import os
    import tempfile
    path = _GENERATED.get("path")
    if path is None:
        enable_rigify()
        bpy.ops.object.armature_human_metarig_add()
        meta = bpy.context.object
        bpy.ops.pose.rigify_generate()
        bpy.data.objects.remove(meta)
        path = os.path.join(tempfile.mkdtemp(prefix="pinvik-rigify-"), "rig.blend")
        bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
        _GENERATED["path"] = path
    return open_rig(path)


def open_rig(path, name="rig"):
    """Opens a saved file and makes its armature `name` the active object."""
    bpy.ops.wm.open_mainfile(filepath=path)
    rig = bpy.data.objects[name]
    bpy.context.view_layer.objects.active = rig
    return rig


def animate_rigify_limbs(rig, rng, frames=(1, 60, 120, 180, 250), poles=False, ik_stretch=0.0):
    """IK on for every limb, the chains' IK Stretch set, and each IK control keyed on `frames` at random
    points pulled 10-30% towards its limb's root (so reachable), turned a little; with `poles`, the pole
    switch on and the pole controls keyed too."""
    from mathutils import Matrix, Vector
    for control, (root, tip, pole, switch) in RIGIFY_LIMBS.items():
        props = rig.pose.bones[switch]
        props["IK_FK"] = 0.0
        props["pole_vector"] = bool(poles)
        for name in (root, tip):
            rig.pose.bones[name].ik_stretch = ik_stretch
    rig.update_tag()  # the drivers read the switch properties
    bpy.context.view_layer.update()
    start = {c: (rig.pose.bones[c].matrix.copy(), Vector(rig.pose.bones[r].head))
             for c, (r, _, _, _) in RIGIFY_LIMBS.items()}
    for f in frames:
        for control, (matrix, root) in start.items():
            pb = rig.pose.bones[control]
            head = matrix.translation
            turn = Matrix.Rotation(rng.uniform(-0.3, 0.3), 4, Vector(rng.normal(size=3)).normalized())
            where = head + rng.uniform(0.1, 0.3) * (root - head) + Vector(rng.uniform(-0.06, 0.06, 3))
            pb.matrix = Matrix.Translation(where) @ (matrix.to_quaternion() @ turn.to_quaternion()).to_matrix().to_4x4()
            bpy.context.view_layer.update()
            pb.keyframe_insert("location", frame=f)
            pb.keyframe_insert("rotation_quaternion", frame=f)
            if poles:
                pole = rig.pose.bones[RIGIFY_LIMBS[control][2]]
                pole.location = rng.uniform(-0.15, 0.15, 3)
                pole.keyframe_insert("location", frame=f)
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = frames[0], frames[-1]


def heads_tails(obj, names, frames):
    """(F, len(names), 2, 3) armature-space heads and tails as Blender evaluates them on each frame."""
    out = np.empty((len(frames), len(names), 2, 3))
    pose = obj.pose.bones
    for i, f in enumerate(frames):
        bpy.context.scene.frame_set(int(f))
        for j, n in enumerate(names):
            out[i, j, 0], out[i, j, 1] = f64(pose[n].head), f64(pose[n].tail)
    return out
