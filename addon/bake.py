# SPDX-License-Identifier: GPL-3.0-or-later
"""Baking: sample every goal over the range, one native solve_sequence, one bulk write per F-curve.

    report = pinvik.api.bake(obj, 1, 250)          # all enabled targets, into a new action
"""
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from . import api, key_reduction, keyframes, native, pole, rotation_keys
from .errors import PinvikError
from .rig_model import build_skeleton, check_inheritance
from .rig_read import check_armature, read_rig


@dataclass
class TargetSpec:
    """A target read from an IK constraint without touching the user's target list."""
    bone: str
    goal: object
    goal_bone: str = ""
    use_tail: bool = True
    use_rotation: bool = False
    weight: float = 1.0
    rotation_weight: float = 1.0
    chain_count: int = 0
    pole: object = None
    pole_bone: str = ""
    pole_angle: float = 0.0
    constraint: str = ""


@dataclass
class BakeReport:
    armature: str
    frames: np.ndarray               # (F,)
    targets: list                    # effector bone names, (k,)
    residuals: np.ndarray            # (F, k) armature units
    rotation_residuals: np.ndarray   # (F, k) radians
    iterations: np.ndarray           # (F,)
    converged: np.ndarray            # (F,)
    seconds: float
    action: str
    bones: list = field(default_factory=list)
    keyed_frames: np.ndarray = None  # the frames that got keys (all of them without reduction)

    def summary(self):
        r = self.residuals
        return {"armature": self.armature, "frames": int(len(self.frames)), "seconds": self.seconds,
                "frames_per_second": len(self.frames) / self.seconds if self.seconds > 0 else float("inf"),
                "median_residual": float(np.median(r)) if r.size else 0.0,
                "max_residual": float(r.max()) if r.size else 0.0,
                "frames_not_converged": int((~self.converged).sum()), "action": self.action,
                "keys_per_channel": int(len(self.keyed_frames)) if self.keyed_frames is not None else 0}


def constraint_targets(obj):
    """TargetSpecs for the armature's enabled IK constraints (the same mapping as the target list)."""
    out = []
    for pb in obj.pose.bones:
        for con in pb.constraints:
            if con.type != 'IK' or con.target is None or con.mute:
                continue
            out.append(TargetSpec(
                bone=pb.name, goal=con.target, goal_bone=con.subtarget if con.target.type == 'ARMATURE' else "",
                use_tail=con.use_tail, use_rotation=con.use_rotation, weight=con.weight,
                rotation_weight=con.orient_weight,
                chain_count=con.chain_count + (0 if con.use_tail or con.chain_count == 0 else 1),
                pole=con.pole_target,
                pole_bone=con.pole_subtarget if con.pole_target is not None and con.pole_target.type == 'ARMATURE' else "",
                pole_angle=con.pole_angle, constraint=con.name))
    return out


def _replaced_constraints(obj, targets):
    names = {(t.bone, t.constraint) for t in targets if t.constraint}
    return [con for pb in obj.pose.bones for con in pb.constraints
            if con.type == 'IK' and (pb.name, con.name) in names]


def bake(armature_object, frame_start, frame_end, step=1, targets=None, source="targets", new_action=True,
         after="keep", options=None, progress=None, should_cancel=None, max_error=None, rotation_mode=None):
    """Bakes the targets over [frame_start, frame_end] into keys and returns a BakeReport.

    source: "targets" (the enabled target list; default) or "constraints" (the IK constraints).
    new_action: key a copy of the current action (the original keeps a fake user and stays as it was);
    False replaces only the baked channels within the range of the current action.
    after: "keep", "mute" or "remove" the IK constraints that were baked.
    progress(fraction) is called while sampling; should_cancel() returning True stops with nothing written.
    max_error: key only the frames needed so that linear interpolation keeps every effector within this
    distance (armature units) of the full bake; None keys every frame.
    rotation_mode: key the rotations in this mode ('QUATERNION', an Euler order, 'AXIS_ANGLE') and switch
    the baked bones to it; None keeps each bone's own mode.
    """
    steps = bake_steps(armature_object, frame_start, frame_end, step, targets, source, new_action, after, options,
                       max_error, rotation_mode)
    try:
        while True:
            fraction = next(steps)
            if should_cancel is not None and should_cancel():
                steps.close()  # restores the constraints and the frame; nothing was written
                raise PinvikError("Bake cancelled; nothing was written")
            if progress is not None:
                progress(fraction)
    except StopIteration as done:
        return done.value


def bake_steps(armature_object, frame_start, frame_end, step=1, targets=None, source="targets", new_action=True,
               after="keep", options=None, max_error=None, rotation_mode=None):
    """bake() one frame at a time: yields the fraction sampled after each frame (a modal operator
    runs it between events); returns the BakeReport. Closing it early writes nothing."""
    obj = armature_object
    check_armature(obj)
    pk = native.require()
    if step < 1 or frame_end < frame_start:
        raise PinvikError(f"Frame range {frame_start}-{frame_end} step {step} is empty")
    if source not in ("targets", "constraints"):
        raise PinvikError(f"source must be 'targets' or 'constraints', not '{source}'")
    if after not in ("keep", "mute", "remove"):
        raise PinvikError(f"after must be 'keep', 'mute' or 'remove', not '{after}'")
    if rotation_mode is not None and rotation_mode not in ('QUATERNION', 'AXIS_ANGLE', *rotation_keys.EULER_ORDERS):
        raise PinvikError(f"rotation_mode must be 'QUATERNION', 'AXIS_ANGLE' or an Euler order, not '{rotation_mode}'")
    if max_error is not None and not max_error > 0:
        raise PinvikError(f"max_error must be > 0, not {max_error}")
    if targets is None:
        targets = constraint_targets(obj) if source == "constraints" else api.enabled_targets(obj)
    targets = list(targets)
    if not targets:
        raise PinvikError(f"Armature '{obj.name}' has nothing to bake: no enabled "
                          f"{'IK constraints' if source == 'constraints' else 'PinvIK targets'}")
    scene = bpy.context.scene
    frames = np.arange(frame_start, frame_end + 1, step, dtype=np.float64)
    frame_before = scene.frame_current
    replaced = _replaced_constraints(obj, targets)
    muted_before = [c.mute for c in replaced]
    started = time.perf_counter()
    try:
        for c in replaced:  # Blender must not solve what we replace while we sample
            c.mute = True
        scene.frame_set(int(frames[0]))
        rig = read_rig(obj)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        core_targets, poles = api.native_targets(depsgraph, obj, rig, targets)
        check_inheritance(rig, [b for t in core_targets for b in rig.ancestors(t.bone)])
        k = len(targets)
        positions = np.empty((len(frames), k, 3))
        rotations = np.tile(np.eye(3), (len(frames), k, 1, 1))
        pole_positions = np.full((len(frames), k, 3), np.nan)
        for f, frame in enumerate(frames):
            scene.frame_set(int(frame), subframe=float(frame - int(frame)))
            depsgraph = bpy.context.evaluated_depsgraph_get()
            frame_targets, frame_poles = api.native_targets(depsgraph, obj, rig, targets)
            for i, (t, p) in enumerate(zip(frame_targets, frame_poles)):
                positions[f, i] = t.position
                if t.rotation is not None:
                    rotations[f, i] = t.rotation
                if p is not None:
                    pole_positions[f, i] = p
            yield (f + 1) / len(frames)
    finally:
        for c, m in zip(replaced, muted_before):
            c.mute = m
        scene.frame_set(frame_before)

    opt = options if options is not None else api.options_from_settings(obj.pinvik)
    try:
        skel = build_skeleton(rig)
        seq = pk.solve_sequence(skel, rig.basis, core_targets, positions,
                                rotations if any(t.rotation is not None for t in core_targets) else None, opt)
    except ValueError as exc:
        raise PinvikError(f"Armature '{obj.name}': {exc}") from None
    basis = seq.basis
    for i, (t, item) in enumerate(zip(core_targets, targets)):
        if item.pole is not None:
            root = api.chain_root(rig, t)
            for f in range(len(frames)):  # per frame and pole target only; bones stay vectorised
                basis[f] = pole.apply_pole(skel, rig.rest, basis[f], root, positions[f, i],
                                           pole_positions[f, i], item.pole_angle)
    reduction = None if max_error is None else (skel, core_targets, max_error)
    action, keyed = _write(obj, rig, frames, basis, new_action, reduction, rotation_mode)
    if after == "mute":
        for c in replaced:
            c.mute = True
    elif after == "remove":
        for c in replaced:
            c.id_data.pose.bones[_owner(obj, c)].constraints.remove(c)
    changed = np.flatnonzero(np.any(basis != rig.basis[None], axis=(0, 2, 3)))
    return BakeReport(obj.name, frames, [t.bone for t in targets], seq.residuals, seq.rotation_residuals,
                      seq.iterations, seq.converged, time.perf_counter() - started, action.name,
                      [rig.names[b] for b in changed], keyed)


def _owner(obj, constraint):
    for pb in obj.pose.bones:
        if any(c == constraint for c in pb.constraints):
            return pb.name
    raise KeyError(constraint.name)


def _write(obj, rig, frames, basis, new_action, reduction=None, rotation_mode=None):
    """One bulk write per F-curve for every bone the bake moved; returns the action and keyed frames."""
    changed = np.flatnonzero(np.any(basis != rig.basis[None], axis=(0, 2, 3)))
    ad = obj.animation_data
    current = ad.action if ad is not None else None
    if new_action and current is not None:
        current.use_fake_user = True  # the original stays in the file, unchanged
        slot = getattr(ad, "action_slot", None)
        copy = current.copy()
        copy.name = f"{current.name}_baked"
        ad.action = copy
        if slot is not None and keyframes.SLOTTED:
            ad.action_slot = copy.slots[slot.identifier]
    action = keyframes.ensure_action(obj, f"{obj.name}_baked" if new_action else None)
    channels, columns, per_bone = [], [], []
    for b in changed:
        pb = obj.pose.bones[int(b)]
        if rotation_mode is not None and pb.rotation_mode != rotation_mode:
            pb.rotation_mode = rotation_mode  # the keys below drive this mode
        channels += keyframes.rotation_channels(pb.name, pb.rotation_mode)
        values = rotation_keys.channel_values(basis[:, b], pb.rotation_mode, _current_rotation(pb))
        columns.append(values)
        per_bone.append((pb.rotation_mode, values))
        _, scale = rotation_keys.rotations(basis[:, b])
        if np.abs(scale - np.array(pb.scale)[None]).max() > 1e-6:  # stretch moved the scale
            channels += keyframes.pose_bone_channels(pb.name, "scale", 3)
            columns.append(scale)
    keep = np.arange(len(frames))
    if reduction is not None and channels:
        skel, targets, max_error = reduction
        keep = key_reduction.reduce(skel, basis, targets, rig.lengths, [int(b) for b in changed], per_bone,
                                    max_error)
    if channels:
        keyframes.write_keys(obj, action, channels, frames[keep], np.concatenate(columns, axis=1)[keep],
                             interpolation='LINEAR' if reduction is not None else None)
    return action, frames[keep]


def _current_rotation(pb):
    mode = pb.rotation_mode
    if mode == 'QUATERNION':
        return np.array(pb.rotation_quaternion)
    if mode == 'AXIS_ANGLE':
        return None
    return np.array(pb.rotation_euler)
