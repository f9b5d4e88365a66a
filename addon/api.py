# SPDX-License-Identifier: GPL-3.0-or-later
"""The Python API for scripts; the operators call the same functions.

    import pinvik
    report = pinvik.api.solve(bpy.data.objects["Armature"])   # all enabled targets
    report.residuals                                          # one per target, armature units
"""
from dataclasses import dataclass

import bpy
import numpy as np

from . import compat, dependencies, goals, keyframes, native, pins, pole, pose_write, sampling
from .errors import PinvikError, require_bool
from .rig_model import basis_from_pose, build_skeleton, named
from .rig_read import check_armature, read_rig


@dataclass
class SolveReport:
    targets: list               # the PINVIK_PG_target items solved, in order
    residuals: np.ndarray       # (k,) effector-to-goal distance, armature units
    rotation_residuals: np.ndarray  # (k,) radians; 0 for position-only targets
    iterations: int
    converged: bool             # every target
    bones: list                 # names of the bones whose pose changed
    target_converged: np.ndarray = None  # (k,) each target within tolerance (groups solve apart)


def enabled_targets(obj, selected_only=False):
    """The armature's enabled targets; with `selected_only`, those whose effector bone is selected
    (all enabled ones when no bone is selected)."""
    items = [t for t in obj.pinvik.targets if t.enabled]
    if selected_only:
        selected = set(compat.selected_bone_names(obj))
        if selected:
            return [t for t in items if t.bone in selected]
    return items


def options_from_settings(settings):
    pk = native.require()
    return pk.Options(method=settings.method, max_iterations=settings.iterations, tolerance=settings.tolerance,
                      rotation_tolerance=settings.tolerance, damping=settings.damping,
                      rest_weight=settings.rest_weight, restarts=settings.restarts,
                      warm_start=settings.bake_start == 'PREVIOUS')


def native_targets(depsgraph, obj, rig, targets, frame_only=False, world=None):
    """pinvik_core.Target per target item, goals in armature space, and the pole position per target
    (None without a pole); PinvikError names what is wrong. `frame_only`: for a solve of this frame
    (see dependencies.check_chains). `world`: see goals.armature_space."""
    pk = native.require()
    out, poles = [], []
    for i, t in enumerate(targets):
        what = f"Target {i + 1} ('{t.bone}')"
        bone = rig.index(t.bone, what=f"{what}: effector bone")
        m = goals.armature_space(depsgraph, obj, t.goal, t.goal_bone, what, world)
        rotation = goals.rotation_of(m) if t.use_rotation else None
        out.append(pk.Target(bone, m[:3, 3], rotation=rotation, weight=t.weight, rotation_weight=t.rotation_weight,
                             chain=t.chain_count, use_tail=t.use_tail))
        poles.append(goals.armature_space(depsgraph, obj, t.pole, t.pole_bone, f"{what} pole", world)[:3, 3]
                     if t.pole is not None else None)
    # The native FK composes every inheritance mode as Blender does; the bones above the chains are
    # taken as Blender evaluates them all the same (held_pose, and the bake's sampled poses).
    moving = {rig.names[b] for t in out for b in rig.chain_bones(t)}
    replaced = {(t.bone, t.constraint) for t in targets if getattr(t, "constraint", "")}
    dependencies.check_chains(obj, moving | {rig.names[t.bone] for t in out}, replaced, frame_only)
    for i, t in enumerate(targets):
        what = f"Target {i + 1} ('{t.bone}')"
        dependencies.check_goal(obj, t.goal, t.goal_bone, moving, what)
        if t.pole is not None:
            dependencies.check_goal(obj, t.pole, t.pole_bone, moving, f"{what} pole")
    return out, poles


def held_pose(depsgraph, obj, rig, moving, rigid=()):
    """The basis to solve from: rig.basis, except that when a bone above the chains has an acting
    constraint (Rigify's torso and the MCH bones under it), every bone above the chains gets the basis
    that makes the solver's FK give Blender's evaluated pose; so do the `rigid` bones a drag passes
    through (also one at the top of its chain, or the dragged bone itself), and the bones above them."""
    held = sorted({a for b in list(moving) + list(rigid) for a in rig.ancestors(b)} - set(moving))
    names = [rig.names[b] for b in held]
    if not any(any(dependencies.acts(c) for c in obj.pose.bones[n].constraints) for n in names):
        return rig.basis
    source = rig.source if rig.source is not None else np.arange(len(rig.names))
    buf = np.empty(len(obj.pose.bones) * 16, dtype=np.float32)
    pose = sampling.pose_matrices(obj, depsgraph, source, buf).astype(np.float64)
    start = rig.basis.copy()
    start[held] = basis_from_pose(rig, pose[None], held)[0]
    return start


def solve(armature_object, targets=None, options=None, insert_keyframes=None):
    """Solves the armature's pose for `targets` (default: every enabled target) at the current frame.

    Everything is checked before anything is written: on PinvikError the pose is as it was.
    """
    return solve_pose(armature_object, targets, options, insert_keyframes)


def solve_pose(armature_object, targets=None, options=None, insert_keyframes=None, keys_later=False):
    """solve(), and with `keys_later` the keys checked as if keying but not written (live goals key
    once a transform is over: nothing is written when they could not be)."""
    obj = armature_object
    check_armature(obj)
    if insert_keyframes is not None:  # a string "no" is true: it would key
        require_bool("insert_keyframes", insert_keyframes)
    settings = obj.pinvik
    targets = enabled_targets(obj) if targets is None else list(targets)
    if not targets:
        raise PinvikError(f"Armature '{obj.name}' has no enabled PinvIK targets; add one or read the IK constraints")
    pk = native.require()
    rig = read_rig(obj)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    core_targets, poles = native_targets(depsgraph, obj, rig, targets, frame_only=True)
    opt = options if options is not None else options_from_settings(settings)
    moving = sorted({b for t in core_targets for b in rig.chain_bones(t)})
    start = held_pose(depsgraph, obj, rig, moving)
    try:
        skel = build_skeleton(rig)
        result = pk.solve(skel, start, core_targets, opt)
    except ValueError as exc:
        raise PinvikError(f"Armature '{obj.name}': {named(rig, str(exc))}") from None
    basis = result.basis
    for t, p, item in zip(core_targets, poles, targets):
        if p is not None:
            root = rig.chain_bones(t)[-1]
            basis = pole.apply_pole(skel, basis, root, t.position, p, item.pole_angle, rig.names[root])

    changed = [b for b in moving if np.any(basis[b] != rig.basis[b])]  # held bones are never written
    pose_bones = obj.pose.bones
    key = insert_keyframes if insert_keyframes is not None else settings.insert_keyframes
    if key or keys_later:  # refusals first: nothing is written when the keys cannot be
        keyframes.check_writable(obj, [c for b in changed for c in keyframes.rotation_channels(
            rig.names[b], pose_bones[int(b)].rotation_mode)])
    for b in changed:
        pose_write.write_rotation(pose_bones[int(b)], basis[b])
    if key:
        keyframes.key_rotations_now(obj, [pose_bones[int(b)] for b in changed])
    for t, r, rr in zip(targets, result.residuals, result.rotation_residuals):
        t.residual, t.rotation_residual = float(r), float(rr)
    return SolveReport(targets, result.residuals, result.rotation_residuals, result.iterations, result.converged,
                       [rig.names[b] for b in changed], result.target_converged)


def pin(armature_object, bone, state=True, rotation=False):
    """Pins the bone `bone` (or unpins it, state=False): while other bones are dragged its tail, and with
    `rotation` its rotation too, stays where it is in world space. Stored on the pose bone, in the file."""
    pins.set_pin(armature_object, bone, state, rotation)


def unpin_all(armature_object):
    """Unpins every bone of the armature; returns how many were pinned."""
    return pins.unpin_all(armature_object)


def drag(armature_object, bone, position, use_tail=True, chain=0, insert_keyframes=None):
    """Moves the tail (or with use_tail=False the head) of `bone` to `position` (world space), every pin
    held, and writes the pose as plain rotations; `chain`: most bones to turn (0: up to the root, or to
    the first bone a constraint or driver moves). Keys the bones that moved at the current frame when
    auto-keying is on (or `insert_keyframes` says so). Returns a pinvik.drag.DragReport with the dragged
    bone's residual and each pin's. On PinvikError nothing is written."""
    from . import drag as _drag
    return _drag.drag(armature_object, bone, position, use_tail, chain, insert_keyframes)


def bake(armature_object, frame_start, frame_end, step=1, **kwargs):
    """Bakes targets over a frame range into keys; see pinvik.bake.bake for the options. Given a list of
    armatures, bakes them all in one pass over the frames and returns a list of reports."""
    from . import bake as _bake
    return _bake.bake(armature_object, frame_start, frame_end, step, **kwargs)
