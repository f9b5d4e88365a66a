# SPDX-License-Identifier: GPL-3.0-or-later
"""Pose-bone bases over a frame range from the armature's own F-curves, without frame_set.

A bake that starts every frame from the keyed pose needs each bone's matrix_basis on every frame; after
a first bake, every chain bone is keyed. Read by a frame_set sweep that evaluates the armature, that
costs 0.24 ms a frame on the benchmark's metarig (four times the whole first bake). When nothing but
the armature's action moves the bones read, on any frame (no driver on them, no NLA, no constraint on
them, no IK acting, no key or driver on any constraint, no Armature-data animation, the armature in
Pose Position), Blender's matrix_basis is BKE_pchan_to_mat4 of the bone's channels: location
(dropped for a bone connected to its parent), then the rotation in the bone's mode (a quaternion
normalised, a zero one read as (0, 1, 0, 0); an axis-angle's axis normalised, a zero axis no
rotation; Euler angles in their order), times diag(scale). Those channels on any frame are their
F-curves' values (fcurve_sampling.channel_values), the others the bones' current values.
"""
import bpy
import numpy as np

from . import fcurve_sampling, rotation_keys
from .keyframes import object_fcurves

_TRANSFORMS = ("location", "rotation_quaternion", "rotation_euler", "rotation_axis_angle", "scale")


def _prefix(name):
    return f'pose.bones["{bpy.utils.escape_identifier(name)}"].'


def direct(obj, names):
    """True when the bases of the named bones of armature `obj` on every frame follow from its action's
    F-curves alone (see above), with IK constraints silenced as a bake silences them. Conservative:
    anything that could pose them otherwise, now or on another frame, says False (the sweep reads it)."""
    if bpy.context.scene.render.frame_map_old != bpy.context.scene.render.frame_map_new:
        return False
    data = obj.data
    if data.pose_position != 'POSE' or (data.animation_data is not None and (
            data.animation_data.action is not None or len(data.animation_data.drivers)
            or len(data.animation_data.nla_tracks))):
        return False
    if any(not c.mute for n in names for c in obj.pose.bones[n].constraints):
        return False
    if any(not c.mute and c.type in ('IK', 'SPLINE_IK') for pb in obj.pose.bones for c in pb.constraints):
        return False
    ad = obj.animation_data
    if ad is None:
        return True
    prefixes = tuple(_prefix(n) for n in names)
    # A driver on those bones, or on any constraint (one that is muted now may act on another frame).
    if any(fc.data_path.startswith(prefixes) or ".constraints[" in fc.data_path for fc in ad.drivers):
        return False
    if not fcurve_sampling.plays_as_keyed(ad):
        return False
    if ad.action is None:
        return True
    transforms = tuple(p + t for p in prefixes for t in _TRANSFORMS)
    for fc in object_fcurves(obj, ad.action):
        path = fc.data_path
        if ".constraints[" in path:  # keys that switch a constraint, here or anywhere
            return False
        if not path.startswith(prefixes):
            continue
        # Only transform channels read as Blender plays them: any other setting of theirs keyed (IK
        # settings, the rotation mode, B-Bone shape) takes the sweep.
        if not (path.startswith(transforms) and path[path.rfind(".") + 1:] in _TRANSFORMS
                and fcurve_sampling.readable(fc)):
            return False
    return True


def bases(obj, names, frames):
    """(F, len(names), 4, 4) matrix_basis of the named bones of a `direct` armature on `frames`."""
    frames = np.asarray(frames, dtype=np.float64)
    ad = obj.animation_data
    fcurves = object_fcurves(obj, ad.action) if ad is not None and ad.action is not None else []
    by_bone = {}
    for fc in fcurves:
        path = fc.data_path
        if path.startswith('pose.bones["'):
            by_bone.setdefault(path[:path.rfind(".") + 1], []).append(fc)
    out = np.zeros((len(frames), len(names), 4, 4))
    out[:, :, 3, 3] = 1.0
    for i, name in enumerate(names):
        pb, prefix = obj.pose.bones[name], _prefix(name)
        mode = pb.rotation_mode
        rotation = ("rotation_quaternion" if mode == 'QUATERNION' else
                    "rotation_axis_angle" if mode == 'AXIS_ANGLE' else "rotation_euler")
        wanted = {prefix + ch: getattr(pb, ch) for ch in ("location", rotation, "scale")}
        ch = fcurve_sampling.channel_values(by_bone.get(prefix, ()), wanted, frames)
        rot = ch[prefix + rotation]
        if mode == 'QUATERNION':  # Blender's normalize_qt: a zero quaternion is (0, 1, 0, 0)
            rot = np.where(np.linalg.norm(rot, axis=1, keepdims=True) == 0, [0.0, 1.0, 0.0, 0.0], rot)
        R = rotation_keys.matrices(rot, mode)
        out[:, i, :3, :3] = R * ch[prefix + "scale"][:, None, :]
        if not obj.data.bones[name].use_connect:  # Blender drops a connected bone's location
            out[:, i, :3, 3] = ch[prefix + "location"]
    return out
