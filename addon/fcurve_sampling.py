# SPDX-License-Identifier: GPL-3.0-or-later
"""World matrices of objects moved only by their own F-curves, evaluated without frame_set.

A goal empty keyed in its action, with no parent, constraint, driver, NLA, rigid body or time
remapping, has a world matrix Blender builds from its channels alone (BKE_object_to_mat4):
translation = location + delta_location, linear part = delta rotation @ rotation @ diag(scale *
delta_scale), quaternions and axis-angle axes normalised. Its F-curves give those channels on any
frame (FCurve.evaluate applies the curve's modifiers and extrapolation), so sampling such goals needs
no scene evaluation at all; a channel without an F-curve (or with a muted or empty one) keeps the
object's current value. Anything
else (a muted or non-default active action, an animated rotation mode, a disabled collection) takes
the frame_set path.
"""
import mathutils
import numpy as np

from .keyframes import object_fcurves

_CHANNELS = {"location": 3, "delta_location": 3, "scale": 3, "delta_scale": 3, "rotation_euler": 3,
             "delta_rotation_euler": 3, "rotation_quaternion": 4, "delta_rotation_quaternion": 4,
             "rotation_axis_angle": 4}


def direct(obj, scene, enabled):
    """True when `obj`'s world matrix on every frame follows from its own F-curves (see above);
    `enabled`: pointers of the objects the view layer evaluates."""
    if obj.type == 'ARMATURE' or obj.parent is not None or len(obj.constraints) or obj.rigid_body is not None:
        return False
    if obj.as_pointer() not in enabled:
        return False
    if scene.render.frame_map_old != scene.render.frame_map_new:
        return False
    ad = obj.animation_data
    if ad is None:
        return True
    if len(ad.drivers) or not plays_as_keyed(ad):
        return False
    if ad.action is None:
        return True
    # An animated rotation mode changes what the channels mean; animated visibility, whether Blender
    # evaluates the object at all.
    curves = object_fcurves(obj, ad.action)
    return not any(fc.data_path in ("rotation_mode", "hide_viewport") for fc in curves) and \
        all(readable(fc) for fc in curves if fc.data_path in _CHANNELS)


def plays_as_keyed(ad):
    """Whether AnimData `ad` plays its action's curves as they are: no NLA, not in tweak mode, the
    action (if any) at full influence, Replace, Hold."""
    if len(ad.nla_tracks) or getattr(ad, "use_tweak_mode", False):
        return False
    return ad.action is None or (ad.action_blend_type == 'REPLACE' and ad.action_influence == 1.0
                                 and ad.action_extrapolation == 'HOLD')


def readable(fc):
    """Whether channel_values reads `fc` as Blender's animation system plays it: not in a muted group
    (what Blender then does differs between versions), a valid path, and not empty with modifiers (Blender
    may make values of those or skip them)."""
    if fc.group is not None and fc.group.mute:
        return False
    if not getattr(fc, "is_valid", True):
        return False
    return len(fc.keyframe_points) > 0 or len(fc.modifiers) == 0


def _channels(obj, frames):
    """{data path: (F, size), or (1, size) where no F-curve moves it} of every transform channel on
    `frames` ((F,) float64)."""
    defaults = {path: getattr(obj, path) for path in _CHANNELS}
    ad = obj.animation_data
    fcurves = () if ad is None or ad.action is None else object_fcurves(obj, ad.action)
    return channel_values(fcurves, defaults, frames)


def channel_values(fcurves, defaults, frames):
    """{data path: (F, size) values on `frames`, or (1, size) where no F-curve moves it} of each channel
    in `defaults` ({data path: its current value, a sequence}) as Blender's animation system sets it from
    `fcurves` (each one `readable`): a muted curve, and one with neither keys nor modifiers, leave the
    value as it is (Blender skips them: BKE_fcurve_is_empty)."""
    out = {path: np.array(value, dtype=np.float64).reshape(1, -1) for path, value in defaults.items()}
    for fc in fcurves:
        path = fc.data_path
        if path not in out or fc.mute or not 0 <= fc.array_index < out[path].shape[1] or _empty(fc):
            continue
        if len(out[path]) == 1:
            out[path] = np.repeat(out[path], len(frames), axis=0)
        column = out[path][:, fc.array_index]  # a view: written in place
        rest = _take_keys(fc, frames, column)
        evaluate = fc.evaluate
        column[rest] = [evaluate(frames[f]) for f in rest]
    return out


def _empty(fc):
    """No keys and no modifiers: Blender does not evaluate it (BKE_fcurve_is_empty)."""
    return len(fc.keyframe_points) == 0 and len(fc.modifiers) == 0


def _take_keys(fc, frames, column):
    """Writes into `column` the values on the frames where `fc` has a key, read in bulk: a curve passes
    exactly through its keys, whatever their interpolation or handles (Blender returns a key's value on
    its frame before it interpolates; checked against FCurve.evaluate in the tests). A curve with
    modifiers, or two keys on one frame, gets none. Returns the indices of the frames left to evaluate."""
    keys = fc.keyframe_points
    n = len(keys)
    if n == 0 or len(fc.modifiers):
        return range(len(frames))
    co = np.empty(2 * n, dtype=np.float32)  # Blender's own type: a third of the cost of float64
    keys.foreach_get("co", co)
    x, y = co[0::2].astype(np.float64), co[1::2].astype(np.float64)
    if n > 1 and not (x[1:] > x[:-1]).all():
        return range(len(frames))
    at = np.minimum(np.searchsorted(x, frames), n - 1)
    hit = x[at] == frames
    column[hit] = y[at[hit]]
    return np.flatnonzero(~hit)


def _rotations(obj, rot, drot, frames_count):
    """(F, 3, 3) delta rotation @ rotation in the object's rotation mode."""
    mode = obj.rotation_mode
    # One conversion per distinct value: a rotation that is not animated costs one call.
    cache = {}

    def matrix(values, delta):
        key = (tuple(values), delta)
        m = cache.get(key)
        if m is None:
            if mode == 'QUATERNION':
                m = mathutils.Quaternion(values).normalized().to_matrix()
            elif mode == 'AXIS_ANGLE':
                axis = mathutils.Vector(values[1:])
                m = mathutils.Matrix.Rotation(values[0], 3, axis.normalized()) if axis.length > 0 else \
                    mathutils.Matrix.Identity(3)
            else:
                m = mathutils.Euler(values, mode).to_matrix()
            m = cache[key] = np.array(m, dtype=np.float64)
        return m

    if (rot == rot[0]).all() and (drot == drot[0]).all():  # not animated: one matrix for every frame
        return np.broadcast_to(matrix(drot[0], True) @ matrix(rot[0], False), (frames_count, 3, 3))
    rot, drot = (np.broadcast_to(v, (frames_count, v.shape[1])) for v in (rot, drot))
    out = np.empty((frames_count, 3, 3))
    for f in range(frames_count):
        out[f] = matrix(drot[f], True) @ matrix(rot[f], False)
    return out


def world_matrices(obj, frames):
    """(F, 4, 4) world matrix of a `direct` object on `frames`."""
    frames = np.asarray(frames, dtype=np.float64)
    ch = _channels(obj, frames)
    mode = obj.rotation_mode
    if mode == 'QUATERNION':
        rot, drot = ch["rotation_quaternion"], ch["delta_rotation_quaternion"]
    elif mode == 'AXIS_ANGLE':
        rot = ch["rotation_axis_angle"]
        drot = np.array([[0.0, 0.0, 1.0, 0.0]])  # Blender keeps no delta axis-angle in RNA
    else:
        rot, drot = ch["rotation_euler"], ch["delta_rotation_euler"]
    R = _rotations(obj, rot, drot, len(frames))
    out = np.zeros((len(frames), 4, 4))
    out[:, :3, :3] = R * (ch["scale"] * ch["delta_scale"])[:, None, :]
    out[:, :3, 3] = ch["location"] + ch["delta_location"]
    out[:, 3, 3] = 1.0
    return out
