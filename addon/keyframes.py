# SPDX-License-Identifier: GPL-3.0-or-later
"""Keyframe writer shared by solving and baking: bulk F-curve writes on legacy and slotted actions.

Legacy actions keep F-curves in ``action.fcurves``, slotted ones (4.4+) in a slot's channelbag;
``compat`` says which this Blender has (5.0 removed ``Action.fcurves``). On 4.4+ this module uses
only the channelbag path, so it also runs on 5.x.

Public API:
    ensure_action(obj, name=None) -> Action
    object_fcurves(obj, action) -> [FCurve]            (read only)
    check_writable(obj, channels)                      (refusals before the first write)
    channel_fcurves(action, obj, api=None) -> LegacyChannels | SlottedChannels
    write_keys(obj, action, channels, frames, values, interpolation=None, api=None) -> [FCurve]
    pose_bone_channels(bone_name, prop, count) -> [(data_path, index, group_name)]
    rotation_channels(bone_name, rotation_mode) -> [(data_path, index, group_name)]
    key_rotations_now(obj, pose_bones)                 (their rotations at the current frame)
"""
import bpy
import numpy as np

from . import compat
from .errors import PinvikError
from .rotation_keys import EULER_ORDERS

# Keys whose frame lies within this many frames of [frames.min(), frames.max()] are replaced,
# and new frames must be further apart than this. 4.x's fcurve.update() merges keys closer than
# 0.01 frames (measured on 4.5; 3.4 keeps them), which would otherwise fuse a kept user key
# with a new boundary key.
FRAME_EPS = 0.01


# Written on new keys as keyframe_insert does (keyframe_points.add leaves them 0); they only
# matter if the user later switches the keys to BACK or ELASTIC interpolation.
_NEW_KEY_DEFAULTS = (("back", 1.70158), ("amplitude", 0.8), ("period", 4.1))


def ensure_action(obj, name=None):
    """The object's action, or a new one (named `name`, default "<obj>Action") assigned to it.

    On 4.4+ also makes sure the object uses a slot of it: Blender picks a matching slot on
    assignment when it can; otherwise a new slot for this ID is created and assigned.
    `name` is ignored when the object already has an action.
    """
    ad = obj.animation_data or obj.animation_data_create()
    action = ad.action
    if action is None:
        action = bpy.data.actions.new(name or obj.name + "Action")
        ad.action = action
    if compat.SLOTTED and compat.action_slot(ad) is None:
        compat.new_slot(ad, action, getattr(obj, "id_type", "OBJECT"), obj.name)
    return action


class LegacyChannels:
    """F-curves in `action.fcurves` (Blender < 4.4; on 4.4/4.5 this sees the first slot only)."""

    def __init__(self, action):
        self.action = action
        self.fcurves = action.fcurves
        self.groups = action.groups

    def find(self, data_path, index):
        return self.fcurves.find(data_path, index=index)

    def ensure(self, data_path, index, group_name):
        """Find or create the F-curve; a new one goes into group `group_name` (made if missing)."""
        fc = self.fcurves.find(data_path, index=index)
        if fc is None:
            if group_name:
                fc = self.fcurves.new(data_path, index=index, action_group=group_name)
            else:
                fc = self.fcurves.new(data_path, index=index)
        return fc


class SlottedChannels:
    """F-curves in the channelbag of one slot (Blender 4.4+), made with its layer/strip if missing."""

    def __init__(self, action, slot):
        self.action = action
        self.slot = slot
        if len(action.layers) == 0:
            action.layers.new("Layer")
        layer = action.layers[0]
        if len(layer.strips) == 0:
            layer.strips.new(type='KEYFRAME')
        self.channelbag = layer.strips[0].channelbag(slot, ensure=True)
        self.fcurves = self.channelbag.fcurves
        self.groups = self.channelbag.groups

    def find(self, data_path, index):
        return self.fcurves.find(data_path, index=index)

    def ensure(self, data_path, index, group_name):
        """Find or create the F-curve; a new one goes into group `group_name` (made if missing)."""
        fc = self.fcurves.find(data_path, index=index)
        if fc is None:
            fc = self.fcurves.new(data_path, index=index)
            if group_name:
                fc.group = self.groups.get(group_name) or self.groups.new(group_name)
        return fc


def channel_fcurves(action, obj, api=None):
    """Find-or-create access to the F-curves `obj` animates with `action`.

    api=None picks the channelbag of the object's slot on 4.4+ and `action.fcurves` before;
    api="legacy" forces `action.fcurves` (for tests on 4.4/4.5; gone in 5.0), api="slotted" the
    channelbag. The slotted path needs `action` assigned to `obj` with a slot (see ensure_action).
    """
    if api is None:
        api = "slotted" if compat.SLOTTED else "legacy"
    if api == "legacy":
        if not compat.ACTION_FCURVES:
            raise ValueError(f"Action.fcurves is gone in Blender {bpy.app.version_string}")
        return LegacyChannels(action)
    if api != "slotted":
        raise ValueError(f"api must be None, 'legacy' or 'slotted', not {api!r}")
    if not compat.SLOTTED:
        raise ValueError(f"slotted actions need Blender 4.4+, this is {bpy.app.version_string}")
    ad = obj.animation_data
    slot = compat.action_slot(ad) if ad is not None and ad.action == action else None
    if slot is None:
        raise ValueError(f"object {obj.name!r} does not use a slot of action {action.name!r}; "
                         "call ensure_action first")
    return SlottedChannels(action, slot)


def object_fcurves(obj, action):
    """The F-curves `obj` animates with `action`, read only (nothing is created)."""
    if not compat.SLOTTED:
        return list(action.fcurves)
    slot = compat.action_slot(obj.animation_data)
    return [] if slot is None else [fc for bag in compat.channelbags(action, slot) for fc in bag.fcurves]


def check_writable(obj, channels, into_copy=False):
    """Refuses, naming the object and the channel, what write_keys could not write as the user sees it;
    run before the first write. NLA tweak mode: keys would land at scene frames in the tweaked strip's
    action, whose frames differ. An F-curve holding baked samples (Keys to Samples) takes no keys, nor
    does a locked one (Blender's own keying skips it). A linked action is read-only (keys written to it
    would be lost on save), unless `into_copy`: the keys go into a local copy of it (a bake's new action)."""
    ad = obj.animation_data
    if ad is None:
        return
    if ad.use_tweak_mode:
        raise PinvikError(f"'{obj.name}' is in NLA tweak mode (editing a strip's action); leave tweak mode "
                          "(Tab in the NLA editor) before PinvIK writes keys")
    if ad.action is None:
        return
    if not into_copy and ad.action.library is not None:
        raise PinvikError(f"'{obj.name}': its action '{ad.action.name}' is linked from a library and cannot take "
                          "keys; make it local (or bake into a new action) first")
    wanted = {(path, index) for path, index, _ in channels}
    for fc in object_fcurves(obj, ad.action):
        if (fc.data_path, fc.array_index) not in wanted:
            continue
        if len(fc.sampled_points):
            raise PinvikError(f"'{obj.name}': the F-curve {fc.data_path}[{fc.array_index}] of action "
                              f"'{ad.action.name}' holds baked samples, not keys; convert it with "
                              "Channel > Samples to Keys first")
        if fc.lock:
            raise PinvikError(f"'{obj.name}': the F-curve {fc.data_path}[{fc.array_index}] of action "
                              f"'{ad.action.name}' is locked; unlock it to key it")


def _interpolation_value(name):
    items = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items
    if name not in items:
        raise ValueError(f"interpolation {name!r} is not one of {sorted(items.keys())}")
    return items[name].value


class _NewKeys:
    """The keys write_keys adds, made once for all its curves: every curve's (frame, value) pairs as
    keyframe_points stores them (float32), and the columns new keys get."""

    def __init__(self, frames, values, interp):
        self.first, self.last = frames[0], frames[-1]  # float64: the range replaced, as given
        self.co = np.empty((values.shape[1], len(frames), 2), np.float32)
        self.co[:, :, 0] = frames
        self.co[:, :, 1] = values.T
        self.interp = interp
        x = self.co[0, :, 0]
        # Sorted and distinct as stored (float32): handles_recalc (3.5+) may then stand for update().
        self.rising = bool(np.all(x[1:] > x[:-1]))
        self._columns = {}

    def defaults(self, total):
        """(prop, column) of _NEW_KEY_DEFAULTS for a curve of `total` new keys."""
        if total not in self._columns:
            self._columns[total] = [(prop, np.full(total, value, np.float32)) for prop, value in _NEW_KEY_DEFAULTS]
        return self._columns[total]


def _replace_range(fc, keys, c):
    """Replace fc's keys in [frames[0], frames[-1]] by keys.co[c] (the new keys of channel c, frames
    sorted and distinct).

    Kept keys stay in their slots: only the replaced ones are removed and the new ones appended,
    then fcurve.update() sorts (by swapping whole keys) and recomputes auto handles (a curve of new
    keys only, already sorted, has its handles recomputed alone). Handle types
    are never written, because foreach_get("handle_left_type") returns garbage on 3.4 (measured);
    new keys keep the AUTO_CLAMPED handles keyframe_points.add gives them. The other fields are
    round-tripped with foreach_get/foreach_set, which leaves the kept keys' values identical.
    """
    if len(fc.sampled_points):
        raise ValueError(f"F-curve {fc.data_path}[{fc.array_index}] holds baked samples, "
                         "not keyframes; convert it to keyframes first")
    co, interp = keys.co[c], keys.interp
    kp = fc.keyframe_points
    n_old = len(kp)
    if n_old:
        old = np.empty(2 * n_old, np.float32)
        kp.foreach_get("co", old)
        x = old[0::2]
        gone = np.flatnonzero((x >= keys.first - FRAME_EPS) & (x <= keys.last + FRAME_EPS))
        if len(gone) == n_old:
            kp.clear()
        else:
            # No bulk removal of a subset exists; fast=True defers handle work to update().
            for i in gone[::-1].tolist():
                kp.remove(kp[i], fast=True)
    n_keep = len(kp)
    n_new = len(co)
    kp.add(n_new)
    total = n_keep + n_new

    if n_keep == 0:  # a curve of new keys only (a bake into a new action): set, nothing to read back
        # update() computes the new keys' auto-clamped handles from their points alone: the same
        # handles whether or not they were set before (measured on 3.4 and 5.3), so they are not.
        kp.foreach_set("co", co.ravel())
        for prop, column in keys.defaults(total):
            kp.foreach_set(prop, column)
        if interp is not None:
            kp.foreach_set("interpolation", np.full(total, interp, np.int32))
        # Keys sorted and distinct as stored need no sort: handles alone (3.5+) spare update()'s pass
        # over the keys (the same handles; 0.9 ms of 3.3 for 32 curves of 1000 keys, on 4.5 and 5.3).
        if keys.rising and hasattr(kp, "handles_recalc"):
            kp.handles_recalc()
        else:
            fc.update()
        return
    for prop in ("co", "handle_left", "handle_right"):
        buf = np.empty((total, 2), np.float32)
        kp.foreach_get(prop, buf.ravel())
        buf[n_keep:] = co
        kp.foreach_set(prop, buf.ravel())
    for prop, default in _NEW_KEY_DEFAULTS:
        buf = np.empty(total, np.float32)
        kp.foreach_get(prop, buf)
        buf[n_keep:] = default
        kp.foreach_set(prop, buf)
    if interp is not None:
        buf = np.empty(total, np.int32)
        kp.foreach_get("interpolation", buf)
        buf[n_keep:] = interp
        kp.foreach_set("interpolation", buf)
    fc.update()


def write_keys(obj, action, channels, frames, values, interpolation=None, api=None):
    """Key `values` (F, C) at `frames` (F,) on the C `channels` (data_path, index, group_name).

    Per channel: find or create the F-curve (grouped under group_name), drop its keys whose frame
    lies in [min(frames), max(frames)] (within FRAME_EPS), keep every other key exactly, and add
    the new keys in bulk. `interpolation` (e.g. 'LINEAR') sets the new keys' interpolation; None
    leaves keyframe_points.add's default, BEZIER. Returns the F-curves, in channel order.
    """
    frames = np.asarray(frames, np.float64)
    values = np.asarray(values, np.float64)
    channels = list(channels)
    if frames.ndim != 1:
        raise ValueError(f"frames must be 1-D, got shape {frames.shape}")
    if values.shape != (len(frames), len(channels)):
        raise ValueError(f"values must have shape (frames, channels) = "
                         f"{(len(frames), len(channels))}, got {values.shape}")
    if not (np.isfinite(frames).all() and np.isfinite(values).all()):
        raise ValueError("frames and values must be finite")
    if len(frames) == 0 or not channels:
        return []
    step = np.diff(frames)
    if np.any(step <= 0):  # the rule is rising frames: only then a sorted copy
        order = np.argsort(frames, kind="stable")
        frames, values = frames[order], values[order]
        step = np.diff(frames)
    if np.any(step <= FRAME_EPS):
        raise ValueError(f"frames must be distinct, more than {FRAME_EPS} apart")
    keys = _NewKeys(frames, values, None if interpolation is None else _interpolation_value(interpolation))
    bag = channel_fcurves(action, obj, api)
    out = []
    for c, (data_path, index, group_name) in enumerate(channels):
        fc = bag.ensure(data_path, index, group_name)
        _replace_range(fc, keys, c)
        out.append(fc)
    return out


def pose_bone_channels(bone_name, prop, count):
    """Channels of pose.bones["bone_name"].prop, indices 0..count-1, grouped under the bone."""
    path = f'pose.bones["{bpy.utils.escape_identifier(bone_name)}"].{prop}'
    return [(path, i, bone_name) for i in range(count)]


def rotation_channels(bone_name, rotation_mode):
    """The rotation channels a pose bone in `rotation_mode` is keyed on."""
    if rotation_mode == "QUATERNION":
        return pose_bone_channels(bone_name, "rotation_quaternion", 4)
    if rotation_mode in EULER_ORDERS:
        return pose_bone_channels(bone_name, "rotation_euler", 3)
    if rotation_mode == "AXIS_ANGLE":
        return pose_bone_channels(bone_name, "rotation_axis_angle", 4)
    raise ValueError(f"unknown rotation_mode {rotation_mode!r}")


def key_rotations_now(obj, pose_bones):
    """Keys each pose bone's rotation, in its own mode, at the scene's current frame."""
    from .pose_write import rotation_values  # mathutils-side; the writer itself needs only bpy
    if not pose_bones:
        return
    channels, values = [], []
    for pb in pose_bones:
        channels += rotation_channels(pb.name, pb.rotation_mode)
        values += rotation_values(pb)
    frame = float(bpy.context.scene.frame_current)
    write_keys(obj, ensure_action(obj), channels, np.array([frame]), np.array([values]))


def animated_paths(obj):
    """Data paths the object's action animates for it (read only; nothing is created)."""
    ad = obj.animation_data
    action = ad.action if ad is not None else None
    if action is None:
        return []
    return [fc.data_path for fc in object_fcurves(obj, action)]
