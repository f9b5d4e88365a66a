# SPDX-License-Identifier: GPL-3.0-or-later
"""Baking: sample every goal over the range, one native solve_sequence, one bulk write per F-curve.

    report = pinvik.api.bake(obj, 1, 250)          # all enabled targets, into a new action
"""
import re
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from . import api, compat, fcurve_sampling, flips, goals, key_reduction, keyframes, native, pole, pose_write
from . import pose_fcurves, rotation_keys, sampling
from . import switching as switching_mod
from . import targets as targets_mod
from .errors import PinvikError
from .rig_model import basis_from_pose, build_skeleton, named, poses_of
from .rig_read import check_armature, read_rig


SOLVE_CHUNK = 256      # frames per SequenceSolver.solve call: cancel and progress checks between them
SAMPLING_SHARE = 0.8   # of the progress fraction: sampling the frames, then solving them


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
    target_converged: np.ndarray = None  # (F, k) each target within tolerance on each frame
    # Where `seconds` went, for the whole bake (armatures baked together share one sweep): "sample"
    # (the frame_set sweep and matrix reads), "solve" (solve_sequence and poles), "write" (key values
    # and F-curve writes), "other" (reading rigs, checks). Time spent outside the bake (a modal
    # operator waiting for events, progress callbacks) counts in none of them.
    timings: dict = field(default_factory=dict)
    # Pops: {bone: [frames]} where a baked bone turns by more than flips.ANGLE from the frame before
    # while its goals moved less than flips.GOAL_MOVE of its chain's length (see addon/flips.py).
    flips: dict = field(default_factory=dict)
    # (F, k) whether each target acted on each frame: a bake from IK constraints that a driver switches
    # (Rigify's pole switch) solves on each frame the ones that act; elsewhere residual 0, converged.
    active: np.ndarray = None

    def summary(self):
        r = self.residuals
        return {"armature": self.armature, "frames": int(len(self.frames)), "seconds": self.seconds,
                "frames_per_second": len(self.frames) / self.seconds if self.seconds > 0 else float("inf"),
                "median_residual": float(np.median(r)) if r.size else 0.0,
                "max_residual": float(r.max()) if r.size else 0.0,
                "frames_not_converged": int((~self.converged).sum()),
                "frames_not_converged_per_target": {t: int(n) for t, n in zip(
                    self.targets, (~self.target_converged).sum(axis=0))} if self.target_converged is not None else {},
                "action": self.action,
                "keys_per_channel": int(len(self.keyed_frames)) if self.keyed_frames is not None else 0,
                **{f"seconds_{k}": v for k, v in self.timings.items()},
                "flips": sum(len(f) for f in self.flips.values()), "flips_per_bone": self.flips}


def _replaced_constraints(obj, targets):
    """The IK constraints the targets were read from, as (owning pose bone, constraint)."""
    names = {(t.bone, t.constraint) for t in targets if t.constraint}
    return [(pb, con) for pb in obj.pose.bones for con in pb.constraints
            if con.type == 'IK' and (pb.name, con.name) in names]


def bake(armature_object, frame_start, frame_end, step=1, targets=None, source="targets", new_action=True,
         after="keep", options=None, progress=None, should_cancel=None, max_error=None, rotation_mode=None):
    """Bakes the targets over [frame_start, frame_end] into keys and returns a BakeReport.

    source: "targets" (the enabled target list; default) or "constraints" (the IK constraints).
    new_action: key a copy of the current action (the original keeps a fake user and stays as it was);
    False replaces only the baked channels within the range of the current action.
    after: "keep", "mute" or "remove" the IK constraints that were baked (a constraint whose mute a
    driver sets, as Rigify's pole switch does, is also given influence 0, which the driver leaves alone).
    From the constraints, every IK constraint that acts now or that a driver may switch is read, and each
    frame solves those that act on it, as Blender would (see addon/switching.py).
    progress(fraction) is called as the bake samples the frames (fractions up to SAMPLING_SHARE), then as it
    solves them; should_cancel() returning True at any of those points stops with nothing written.
    max_error: key only the frames needed so that linear interpolation keeps every effector within this
    distance (armature units) of the full bake; None keys every frame.
    rotation_mode: key the rotations in this mode ('QUATERNION', an Euler order, 'AXIS_ANGLE') and switch
    the baked bones to it; None keeps each bone's own mode.
    options: a pinvik_core.Options taken as given, its warm_start too (True, the core's default, starts
    each frame from the one before); None reads the armature's settings, Bake From included.
    """
    steps = bake_steps(armature_object, frame_start, frame_end, step, targets, source, new_action, after, options,
                       max_error, rotation_mode)
    try:
        while True:
            fraction = next(steps)
            if should_cancel is not None and should_cancel():
                raise PinvikError("Bake cancelled; nothing was written")
            if progress is not None:
                progress(fraction)
    except StopIteration as done:
        return done.value
    finally:  # also when a callback raises: restores visibility, constraints and the frame; nothing written
        steps.close()


@dataclass
class _Job:
    """One armature of a bake: what it bakes and the world matrices sampled for it."""
    obj: object
    targets: list
    replaced: list
    rig: object = None
    core_targets: list = None
    arm_world: np.ndarray = None
    goal_world: np.ndarray = None
    pole_world: np.ndarray = None  # (F, p, 4, 4) for the p targets with a pole, in target order
    first: int = 0  # index of its armature among the sampled sources, then its goals, then its poles
    moving: list = None  # rig bones the targets move
    options: object = None  # the pinvik_core.Options it solves with (bake_options, or the caller's)
    posed: bool = False  # whether the pose is sampled (see _prepare)
    keyed: bool = False  # posed, and only its F-curves pose it: its bases come from them (pose_fcurves)
    poses: np.ndarray = None  # (F, n, 4, 4) basis whose still bones follow the sampled pose, or None
    switching: object = None  # switching.Switching of its replaced constraints
    active: np.ndarray = None  # (F, k) bool: the targets that act on each frame

    def take(self, world):
        """Its armature, goal and pole matrices out of the sampled (F, sources, 4, 4)."""
        k, at = len(self.targets), self.first
        self.arm_world, self.goal_world = world[:, at], world[:, at + 1:at + 1 + k]
        self.pole_world = world[:, at + 1 + k:at + 1 + k + sum(t.pole is not None for t in self.targets)]

    def hold(self, pose):
        """The solve's per-frame basis from the sampled `pose` (F, n, 4, 4) (the solve takes the still
        bones as they are, the location and scale of the others)."""
        try:
            self.poses = basis_from_pose(self.rig, pose, range(len(self.rig.names)))
        except PinvikError as exc:
            raise PinvikError(f"Armature '{self.obj.name}': a bone above the baked chains is scaled to zero on some "
                              f"frame ({exc})") from None


def _prepare(job, depsgraph, world=None):
    """Reads the rig at the first frame and decides what the job solves and samples (`world`: see
    goals.armature_space)."""
    full = read_rig(job.obj)  # only the effectors' bones and their ancestors are solved
    job.rig = full.subset([full.names.index(t.bone) for t in job.targets if t.bone in full.names])
    job.core_targets, _ = api.native_targets(depsgraph, job.obj, job.rig, job.targets, world=world)  # checks names
    job.moving = sorted({b for t in job.core_targets for b in job.rig.chain_bones(t)})
    still = [b for b in range(len(job.rig.names)) if b not in job.moving]
    # Sampled on every frame when keys, drivers or constraints move the bones above the chains, or
    # locate or scale the chain bones: the solve follows them (it turns the chains only); and when
    # each frame starts from its own pose, also when they turn the chain bones (Blender's IK starts
    # from the keyed rotation).
    names = job.rig.names
    chain_channels = ("location", "scale") if job.options.warm_start else ("",)
    job.posed = (bool(still) and not sampling.fixed_bones(job.obj, [names[b] for b in still])) or \
        not sampling.fixed_bones(job.obj, [names[b] for b in job.moving], chain_channels)
    job.keyed = job.posed and pose_fcurves.direct(job.obj, names)


def bake_options(obj):
    """The pinvik_core.Options a bake of `obj` solves with when it is given none: the armature's settings,
    Bake From included, on as many threads as Blender itself uses (every core, or what `blender -t N`
    or the render's fixed thread count says: a farm's one-thread jobs stay so)."""
    opt = api.options_from_settings(obj.pinvik)
    opt.threads = bpy.context.scene.render.threads
    return opt


def _samples_quietly(scene, jobs, armatures):
    """Whether sampling can do without frame sets: every goal and pole an object moved by its own
    F-curves only, and the armatures' transforms fixed."""
    sources = _sources(jobs)
    return all(o is not None for o, _ in sources) and not sampling.sets_frames(scene, sources, armatures)


def _prepare_quietly(jobs, depsgraph, frames, known, clock):
    """_prepare of every job without a frame set (their goals sampled into `known` meanwhile, timed as
    sampling); True when that holds for the whole bake.

    Nothing is then evaluated while the IK is silenced, so nothing need be evaluated again once it is
    back: the rig is read as it stands, the goals from their F-curves at the first frame, and the scene
    is left as it was (its next evaluation shows the keys, as after any key written). On 3.4 each of the
    two frame sets this spares re-evaluates what the armature deforms: 33 ms for the benchmark's
    subdivided mesh, more than its whole sampling floor. The rig and its constraints are read at the
    current frame, so they must hold at the first frame too: no key may turn a chain bone (the first
    frame starts from that pose) or set what a constraint does, no pose may be read, and a refusal as
    things stand now is left to be decided at the first frame (False)."""
    def first_frame(goal):  # all frames at once: what sampling takes, at the cost of one
        if goal.as_pointer() not in known:
            begun = time.perf_counter()
            known[goal.as_pointer()] = fcurve_sampling.world_matrices(goal, frames)
            clock["sample"] += time.perf_counter() - begun
        return known[goal.as_pointer()][0]
    try:
        for job in jobs:
            _prepare(job, depsgraph, first_frame)
    except PinvikError:
        return False
    return not any(job.posed or not sampling.fixed_bones(job.obj, [job.rig.names[b] for b in job.moving])
                   or any(".constraints[" in path for path in keyframes.animated_paths(job.obj)) for job in jobs)


def _sources(jobs):
    """What sampling reads on every frame: per job its armature, then its goals, then its poles."""
    sources = []
    for job in jobs:
        job.first = len(sources)
        sources.append((job.obj, None))
        sources += [(t.goal, t.goal_bone) for t in job.targets]
        sources += [(t.pole, t.pole_bone) for t in job.targets if t.pole is not None]
    return sources


def bake_steps(armature_objects, frame_start, frame_end, step=1, targets=None, source="targets", new_action=True,
               after="keep", options=None, max_error=None, rotation_mode=None):
    """bake() a step at a time: yields the fraction done after each frame sampled and each chunk of frames
    solved (a modal operator runs it between events); returns the BakeReport, or a list of them when
    given a list of armatures. Several armatures share one frame_set sweep. Closing it early writes
    nothing."""
    many = isinstance(armature_objects, (list, tuple))
    objects = list(armature_objects) if many else [armature_objects]
    pk = native.require()
    for name, value in (("frame_start", frame_start), ("frame_end", frame_end), ("step", step)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                or not np.isfinite(value):
            raise PinvikError(f"{name} must be a finite number of frames, not {value!r}")
    if step < 1 or frame_end < frame_start:
        raise PinvikError(f"Frame range {frame_start}-{frame_end} step {step} is empty")
    if source not in ("targets", "constraints"):
        raise PinvikError(f"source must be 'targets' or 'constraints', not '{source}'")
    if after not in ("keep", "mute", "remove"):
        raise PinvikError(f"after must be 'keep', 'mute' or 'remove', not '{after}'")
    if rotation_mode is not None and rotation_mode not in ('QUATERNION', 'AXIS_ANGLE', *rotation_keys.EULER_ORDERS):
        raise PinvikError(f"rotation_mode must be 'QUATERNION', 'AXIS_ANGLE' or an Euler order, not '{rotation_mode}'")
    if options is not None and not isinstance(options, pk.Options):
        raise PinvikError(f"options must be a pinvik_core.Options (or None for the armature's settings), "
                          f"not {type(options).__name__}")
    if max_error is not None and not max_error > 0:
        raise PinvikError(f"max_error must be > 0, not {max_error}")
    if targets is not None and len(objects) != 1:
        raise PinvikError("targets can only be given when baking one armature")
    jobs = []
    for obj in objects:
        check_armature(obj)
        chosen = list(targets) if targets is not None else (
            [spec for spec, _ in targets_mod.constraint_targets(obj, include_switched=True)] if source == "constraints"
            else api.enabled_targets(obj))
        if not chosen:
            raise PinvikError(f"Armature '{obj.name}' has nothing to bake: no enabled "
                              f"{'IK constraints' if source == 'constraints' else 'PinvIK targets'}")
        replaced = _replaced_constraints(obj, chosen)
        jobs.append(_Job(obj, chosen, replaced, options=options if options is not None else bake_options(obj),
                         switching=switching_mod.Switching(obj, chosen, replaced)))
    scene = bpy.context.scene
    frames = np.arange(frame_start, frame_end + 1, step, dtype=np.float64)
    frame_before = scene.frame_current
    now = [job.switching.now() for job in jobs]  # what acts on this frame, before anything is silenced
    switched = [job for job in jobs if job.switching.any]
    disabled = [job.obj for job in jobs if job.obj.hide_viewport]  # not evaluated: show them meanwhile
    started = time.perf_counter()
    clock = {"sample": 0.0, "solve": 0.0, "write": 0.0, "paused": 0.0}
    # Goals moved by their own F-curves only need no frame set at all (see _prepare_quietly).
    quiet = not disabled and not switched and _samples_quietly(scene, jobs, objects)
    if quiet:
        depsgraph = bpy.context.evaluated_depsgraph_get()  # as it stands: nothing is silenced yet
    try:
        for obj in disabled:
            obj.hide_viewport = False
        for job in jobs:  # Blender must not solve what we replace while we sample
            job.switching.silence()
        known = {}  # goal pointer -> its world matrices on every frame, from its F-curves
        if quiet:  # a silenced IK counts for what is posed: prepared after silence(), nothing evaluated
            quiet = _prepare_quietly(jobs, depsgraph, frames, known, clock)
        if not quiet:
            scene.frame_set(int(frames[0]))
            depsgraph = bpy.context.evaluated_depsgraph_get()
            for job in jobs:
                _prepare(job, depsgraph)
        sources = _sources(jobs)
        posed_jobs = [job for job in jobs if job.posed and not job.keyed]  # the sweep reads their poses
        probe = (lambda dg: [x for job in switched for x in job.switching.probe(dg)]) if switched else None
        world, poses, probed = yield from _scaled(
            sampling.sample(scene, frames, sources, [job.obj for job in jobs],
                            [(job.obj, job.rig.source) for job in posed_jobs], probe, [job.obj for job in switched],
                            known),
            0.0, SAMPLING_SHARE, clock, "sample")
        known.clear()  # copied into `world`: not held through the solve (5 MB for 4 goals x 10000 frames)
        begun = time.perf_counter()
        for job in jobs:
            if job.keyed:
                job.poses = pose_fcurves.bases(job.obj, job.rig.names, frames)
                bad = np.argwhere(~np.isfinite(job.poses).all(axis=(2, 3)))
                if len(bad):  # a key Blender would pose as NaN
                    f, b = bad[0]
                    raise PinvikError(f"Armature '{job.obj.name}': bone '{job.rig.names[b]}' is keyed to a "
                                      f"non-finite value at frame {frames[f]:g}")
                # Bases this far from singular give no singular frame below them; else the poses are
                # held as sampled ones are, so that a bone above the chains scaled to 0 is refused alike.
                if not (np.abs(np.linalg.det(job.poses[:, :, :3, :3])) > 1e-100).all():
                    job.hold(poses_of(job.rig, job.poses))
        clock["sample"] += time.perf_counter() - begun
    finally:
        for job in jobs:
            job.switching.restore()
        for obj in disabled:
            obj.hide_viewport = True
        if not quiet:
            scene.frame_set(frame_before)

    at = 0
    for job, row in zip(jobs, now):
        job.take(world)
        k = len(job.targets)
        influence = np.broadcast_to(row, (len(frames), k))
        if job.switching.any:
            influence, at = probed[:, at:at + k], at + k
        job.active = job.switching.active(frames, influence)
    for job, pose in zip(posed_jobs, poses):
        job.hold(pose)
    for job in jobs:  # a stretch starts from the keyed scale on every frame, as Blender's IK does:
        stretchy = job.rig.ik.get("ik_stretch")  # the solve then carries only rotations from frame to frame
        if job.poses is None and stretchy is not None and np.any(stretchy[job.moving] > 0):
            job.poses = np.repeat(job.rig.basis[None], len(frames), axis=0)
    solved, share = [], (1.0 - SAMPLING_SHARE) / len(jobs)  # everything checked before anything is written
    for j, job in enumerate(jobs):
        low = SAMPLING_SHARE + j * share
        solved.append((yield from _scaled(_solve(pk, job, frames), low, low + share, clock, "solve")))
    writing = time.perf_counter()
    plans = [_plan(job, frames, skel, basis, max_error, rotation_mode) for job, (skel, _, basis) in zip(jobs, solved)]
    for job, plan in zip(jobs, plans):
        keyframes.check_writable(job.obj, plan.channels, into_copy=new_action)
    undo, cleanup = [], []  # what puts the file back should a write still fail; what to drop after
    try:
        actions = [_write(job.obj, plan, frames, new_action, undo, cleanup) for job, plan in zip(jobs, plans)]
    except Exception:
        for restore in reversed(undo):
            restore()
        raise
    for drop in cleanup:
        drop()
    clock["write"] = time.perf_counter() - writing
    seconds = time.perf_counter() - started - clock.pop("paused")
    timings = {**clock, "other": max(0.0, seconds - sum(clock.values()))}
    reports = []
    for job, (_, stats, _), plan, action in zip(jobs, solved, plans, actions):
        if after == "mute":  # as while sampling: muted, no influence where a driver or keys set the mute
            job.switching.silence()
        elif after == "remove":
            for pb, c in job.replaced:
                pb.constraints.remove(c)
        reports.append(BakeReport(job.obj.name, frames, [t.bone for t in job.targets], stats["residuals"],
                                  stats["rotation_residuals"], stats["iterations"], stats["converged"],
                                  seconds, action.name, [job.rig.names[b] for b in plan.changed],
                                  frames[plan.keep], stats["target_converged"], dict(timings), stats["flips"],
                                  job.active))
    return reports if many else reports[0]


def _scaled(steps, low, high, clock, key):
    """Runs the generator `steps`, yielding its fractions mapped onto [low, high], and returns its value;
    adds the time spent in `steps` to clock[key] and the time suspended at the yields to
    clock["paused"]. Closing this closes `steps` (sampling restores what it hid)."""
    try:
        while True:
            begun = time.perf_counter()
            try:
                fraction = next(steps)
            except StopIteration as done:
                clock[key] += time.perf_counter() - begun
                return done.value
            clock[key] += time.perf_counter() - begun
            begun = time.perf_counter()
            yield low + (high - low) * fraction
            clock["paused"] += time.perf_counter() - begun
    finally:
        steps.close()


def _solve(pk, job, frames):
    """Generator: armature-space goals for all frames at once, a SequenceSolver over chunks of frames
    (yields the fraction of frames solved after each), poles applied; returns (skeleton, stats, basis)."""
    obj, rig = job.obj, job.rig
    try:
        local = _in_armature_space(job.arm_world, job.goal_world)
    except np.linalg.LinAlgError:
        raise PinvikError(f"Armature '{obj.name}' has a singular object transform (a zero scale?)") from None
    bad = np.argwhere(~np.isfinite(local).all(axis=(2, 3)))
    if len(bad):
        f, i = bad[0]
        raise PinvikError(f"Target {i + 1} ('{job.targets[i].bone}'): the goal has a non-finite transform at "
                          f"frame {frames[f]:g}")
    positions = local[:, :, :3, 3]
    rotations = goals.rotation_of(local) if any(t.rotation is not None for t in job.core_targets) else None
    opt = job.options
    n_frames, k = len(frames), len(job.core_targets)
    basis = np.empty((n_frames, len(rig.names), 4, 4))
    stats = {"residuals": np.empty((n_frames, k)), "rotation_residuals": np.empty((n_frames, k)),
             "iterations": np.empty(n_frames, dtype=np.int32), "converged": np.empty(n_frames, dtype=bool),
             "target_converged": np.empty((n_frames, k), dtype=bool)}
    start = rig.basis
    held = job.poses if job.poses is not None else np.broadcast_to(rig.basis, basis.shape)
    chains = [rig.chain_bones(t) for t in job.core_targets]
    anchor_of = flips.anchors(rig.parents, chains)
    anchors = [int(anchor_of.get(b, -1)) for b in job.moving]
    poles = [i for i, item in enumerate(job.targets) if item.pole is not None]
    # The pop count's turns come with the solve when one solver makes every frame and nothing changes
    # its bases after (poles do): measured on the poses it has just computed, not by FK of all again.
    runs = _runs(job.active, SOLVE_CHUNK)
    tracked = [] if runs and not poles and all(on and on == runs[0][2] for _, _, on in runs) else None
    try:
        skel = build_skeleton(rig)
        # Runs of frames on which the same targets act, each solved from the last frame before it; within
        # a run, chunks of one SequenceSolver (together one call's bits), so a long bake can be cancelled
        # and shows progress while it solves.
        solver, solver_on, a, on = None, None, 0, []
        for a, b, on in runs:
            if not on:  # no IK acts: Blender shows the pose beneath
                basis[a:b] = held[a:b]
                stats["residuals"][a:b] = stats["rotation_residuals"][a:b] = 0.0
                stats["iterations"][a:b], stats["converged"][a:b], stats["target_converged"][a:b] = 0, True, True
                solver = None
            else:
                if solver is None or on != solver_on:  # a run begins
                    solver, solver_on = pk.SequenceSolver(skel, start, [job.core_targets[i] for i in on], opt), on
                    if tracked is not None:
                        solver.track_turns(job.moving, anchors)
                seq = solver.solve(positions[a:b, on], None if rotations is None else rotations[a:b, on],
                                   None if job.poses is None else job.poses[a:b], out=basis[a:b])
                if tracked is not None:
                    tracked.append(seq.turns)
                for name, column in stats.items():
                    value = getattr(seq, name)
                    if column.ndim == 2:
                        column[a:b] = 0.0 if column.dtype != bool else True  # the targets that do not act
                        column[a:b, on] = value
                    else:
                        column[a:b] = value
            if opt.warm_start:  # the next run goes on from this one's last frame, else from the held pose
                start = basis[b - 1]
            yield b / n_frames
    except ValueError as exc:  # the solver counts frames from the run's first and targets among those acting
        message = re.sub(r"\bposes\[(\d+)\](?:\[(\d+)\])?", lambda m: f"frame {frames[a + int(m.group(1))]:g}"
                         + (f": bone {m.group(2)}" if m.group(2) else ""), str(exc))
        message = re.sub(r"\btargets\[(\d+)\]", lambda m: f"target {on[int(m.group(1))] + 1} "
                         f"('{job.targets[on[int(m.group(1))]].bone}')" if int(m.group(1)) < len(on) else m.group(0),
                         message)
        raise PinvikError(f"Armature '{obj.name}': {named(rig, message)}") from None
    if poles:
        pole_positions = _in_armature_space(job.arm_world, job.pole_world)[:, :, :3, 3]
        for j, i in enumerate(poles):  # all the frames it acts on in one batch
            on = np.flatnonzero(job.active[:, i])
            if len(on):
                root = rig.chain_bones(job.core_targets[i])[-1]
                basis[on] = pole.apply_pole(skel, basis[on], root, positions[on, i], pole_positions[on, j],
                                            job.targets[i].pole_angle, rig.names[root])
    if tracked:
        turns = np.concatenate(tracked)[1:]  # from each frame to the next; the first has none before it
    else:
        try:
            turns = skel.frame_turns(basis, job.moving, anchors)
        except ValueError as exc:
            raise PinvikError(f"Armature '{obj.name}': {named(rig, str(exc))}") from None
    stats["flips"] = flips.find(frames, turns, job.moving, rig.names, chains, rig.lengths, positions)
    # A switch is the animator's cut: the turn it makes on its frame is not a pop.
    cuts = {float(frames[f + 1]) for f in np.flatnonzero(np.any(job.active[1:] != job.active[:-1], axis=1))}
    stats["flips"] = {bone: kept for bone, hits in stats["flips"].items()
                      if (kept := [f for f in hits if f not in cuts])}
    return skel, stats, basis


def _in_armature_space(arm_world, world):
    """inv(arm_world[f]) @ world[f, i] for (F, 4, 4) and (F, k, 4, 4); one inverse when the armature
    stands still (the usual case: a tenth of the cost of a solve per frame)."""
    if len(arm_world) and (arm_world == arm_world[0]).all():
        return np.linalg.inv(arm_world[0]) @ world  # matmul broadcasts at an eighth of einsum's cost
    return np.linalg.solve(arm_world[:, None], world)


def _runs(active, chunk):
    """(first, end, target indices) of the runs of frames over which the same targets act, each cut
    into pieces of at most `chunk` frames."""
    n = len(active)
    cuts = np.flatnonzero(np.any(active[1:] != active[:-1], axis=1)) + 1
    out = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, n]):
        on = [int(i) for i in np.flatnonzero(active[a])]
        out += [(int(c), int(min(c + chunk, b)), on) for c in range(a, b, chunk)]
    return out


@dataclass
class _Plan:
    """The keys one armature gets, worked out before anything is written."""
    changed: np.ndarray   # rig indices of the bones keyed
    modes: list           # (pose bone, rotation mode to switch it to) where that changes
    channels: list        # (data_path, index, group)
    values: np.ndarray    # (F, channels)
    keep: np.ndarray      # indices of the frames keyed
    reduced: bool         # keys reduced to what linear interpolation needs


def _plan(job, frames, skel, basis, max_error, rotation_mode):
    """The channels and values of every bone the solve changed, each in its own rotation mode (or
    `rotation_mode`), continuous with its current value. Scale is keyed only where the solve (stretch)
    changed it from the bases it started from."""
    obj, rig = job.obj, job.rig
    moving = np.array(job.moving, dtype=np.int64)
    # A bone the solve turned differs on its first frame, as a rule: only the others are compared on
    # every frame (the whole comparison cost the body 1.1-1.6 ms).
    differs = np.any(basis[0, moving] != rig.basis[moving], axis=(1, 2))
    if not differs.all():
        others = moving[~differs]
        differs[~differs] = np.any(basis[:, others] != rig.basis[None, others], axis=(0, 2, 3))
    changed = moving[differs]
    given = job.poses if job.poses is not None else rig.basis[None]  # the scale the user keyed
    modes, channels, columns, per_bone = [], [], [], []
    # Scales and rotation values of every changed bone on every frame in one native call each (per mode).
    # Only a stretch changes a scale: every other solve rebuilds a basis on the scale it started from.
    pk = native.require()
    stretchy = rig.ik.get("ik_stretch")
    scaled = stretchy is not None and len(changed) > 0 and bool(np.any(stretchy[changed] > 0))
    scale_all = pk.basis_scales(basis, changed) if scaled else None
    given_scale = pk.basis_scales(given, changed) if scaled else None
    bones, currents = [], []
    for b in changed:
        pb = obj.pose.bones[rig.names[b]]
        mode = rotation_mode or pb.rotation_mode
        if mode != pb.rotation_mode:  # switched when written; continuity from the current pose in that mode
            modes.append((pb, mode))
            currents.append(pk.rotation_channels(rig.basis[None, b:b + 1], None, mode)[0, 0])
        else:
            currents.append(np.array(pose_write.rotation_values(pb), dtype=np.float64))
        bones.append((pb, mode))
    rotation_of = {}  # bone's place among the changed -> (F, C) channel values; one call per mode
    blocks = []
    for mode in dict.fromkeys(mode for _, mode in bones):
        same = [i for i, (_, m_) in enumerate(bones) if m_ == mode]
        values = pk.rotation_channels(basis, changed[same], mode,
                                      None if mode == 'AXIS_ANGLE' else np.stack([currents[i] for i in same]))
        rotation_of.update((i, values[:, j]) for j, i in enumerate(same))
        blocks.append(values)
    for i, (pb, mode) in enumerate(bones):
        channels += keyframes.rotation_channels(pb.name, mode)
        columns.append(rotation_of[i])
        per_bone.append((mode, rotation_of[i]))
        if scaled and np.abs(scale_all[:, i] - given_scale[:, i]).max() > 1e-6:
            scale = scale_all[:, i]
            channels += keyframes.pose_bone_channels(pb.name, "scale", 3)
            columns.append(scale)
    keep = np.arange(len(frames))
    if max_error is not None and channels:
        keep = key_reduction.reduce(skel, basis, job.core_targets, rig.lengths, [int(b) for b in changed], per_bone,
                                    max_error)
    if not channels:
        values = np.empty((len(keep), 0))
    elif len(blocks) == 1 and len(columns) == len(bones):  # one mode, no scale: the channels as they came
        values = blocks[0].reshape(len(frames), -1)
    else:
        values = np.concatenate(columns, axis=1)
    if max_error is not None:
        values = values[keep]
    return _Plan(changed, modes, channels, values, keep, max_error is not None)


def _write(obj, plan, frames, new_action, undo, cleanup):
    """Keys the plan into the object's action (a copy of it with `new_action`), one bulk write per
    F-curve. Appends to `undo` what puts the file back as it was should any write fail, and to
    `cleanup` what to drop once every write succeeded. Returns the action keyed."""
    ad = obj.animation_data
    current = ad.action if ad is not None else None
    slot = compat.action_slot(ad) if current is not None else None
    identifier = slot.identifier if slot is not None else None
    if current is not None and (new_action or plan.channels):
        copy = current.copy()
        if new_action:  # key the copy; the original stays in the file, unchanged, with a fake user
            copy.name = f"{current.name}_baked"
            fake_user = current.use_fake_user

            def back_to_original():
                compat.assign_action(ad, current, identifier)
                current.use_fake_user = fake_user
                bpy.data.actions.remove(copy)
            undo.append(back_to_original)
            current.use_fake_user = True
            compat.assign_action(ad, copy, identifier)
        else:  # keyed in place: the copy is a backup, put back (for every user) should a write fail

            def from_backup():
                name = current.name
                current.user_remap(copy)
                bpy.data.actions.remove(current)
                copy.name = name
                compat.assign_action(ad, copy, identifier)
            undo.append(from_backup)
            cleanup.append(lambda: bpy.data.actions.remove(copy))
    elif current is None:
        had_data = ad is not None

        def no_action():
            made = obj.animation_data.action if obj.animation_data is not None else None
            if made is not None:
                obj.animation_data.action = None
                if made.users == 0:
                    bpy.data.actions.remove(made)
            if not had_data and obj.animation_data is not None:
                obj.animation_data_clear()
        undo.append(no_action)
    for pb, mode in plan.modes:
        undo.append(lambda pb=pb, before=pb.rotation_mode: setattr(pb, "rotation_mode", before))
        pb.rotation_mode = mode  # the keys below drive this mode
    action = keyframes.ensure_action(obj, f"{obj.name}_baked" if new_action else None)
    if plan.channels:
        keyframes.write_keys(obj, action, plan.channels, frames[plan.keep], plan.values,
                             interpolation='LINEAR' if plan.reduced else None)
    return action
