# SPDX-License-Identifier: GPL-3.0-or-later
"""World matrices over a frame range in one frame_set sweep, evaluating only what the goals need.

A bake needs the goals' matrices on every frame, not the armature's pose, yet a visible armature (and
the meshes it deforms) is evaluated on every frame_set: 80 of the 92 µs per frame of a 159-bone
metarig with four goal empties. So while sampling, each armature being baked whose own object
transform cannot change over time is disabled in the viewport, together with its children and the
objects it deforms (for bakes of DEPENDENTS_FROM_FRAMES frames or more); its world matrix is its
matrix_basis. The depsgraph still evaluates whatever a goal depends on (a goal parented to one of
its bones pulls it back in), so goals stay exact. A goal the user disabled in the viewport is enabled
while sampling. A goal in a disabled or excluded collection, or with animated viewport visibility,
is sampled only when a constraint of the armature pulls it in (and then nothing is hidden), else
refused by name. Visibility and selection are restored when sampling ends, also on cancel or error.
"""
import bpy
import numpy as np

from . import fcurve_sampling
from .errors import PinvikError
from .keyframes import animated_paths


CHUNK = 64  # frames of matrix rows gathered in a Python list before they go into the array
DEPENDENTS_FROM_FRAMES = 100  # shorter bakes leave what an armature deforms visible (see _hideable)


def fixed_transform(obj):
    """True when nothing can move the object itself over time: no parent, object constraints,
    drivers, NLA, rigid body or F-curves outside its pose bones."""
    if obj.parent is not None or len(obj.constraints) or obj.rigid_body is not None:
        return False
    ad = obj.animation_data
    if ad is None:
        return True
    if len(ad.drivers) or len(ad.nla_tracks):
        return False
    return all(path.startswith("pose.bones[") for path in animated_paths(obj))


def fixed_bones(obj, names, props=("",)):
    """True when nothing can change the pose of the named bones over time: no drivers or NLA on the
    armature, no F-curves on those bones (on `props` of them, e.g. location and scale, when given),
    no active constraints on them, and no active IK or Spline IK anywhere in the armature (their
    chains turn the bones above them)."""
    ad = obj.animation_data
    if ad is not None and (len(ad.drivers) or len(ad.nla_tracks)):
        return False
    prefixes = tuple(f'pose.bones["{bpy.utils.escape_identifier(n)}"]{"." + p if p else ""}'
                     for n in names for p in props)
    if any(path.startswith(prefixes) for path in animated_paths(obj)):
        return False
    if any(not c.mute for n in names for c in obj.pose.bones[n].constraints):
        return False
    return not any(not c.mute and c.type in ('IK', 'SPLINE_IK') for pb in obj.pose.bones for c in pb.constraints)


def pose_matrices(obj, depsgraph, bones, buf):
    """(len(bones), 4, 4) evaluated PoseBone.matrix of the bone indices `bones`, read in one foreach_get
    into `buf` (float32, 16 per pose bone of obj)."""
    obj.evaluated_get(depsgraph).pose.bones.foreach_get("matrix", buf)
    return buf.reshape(-1, 4, 4)[bones].transpose(0, 2, 1)  # foreach_get is column-major


def _dependents(obj):
    """Objects that follow `obj`: its children (all levels) and what its Armature modifiers deform."""
    return list(obj.children_recursive) + [o for o in bpy.data.objects
                                           if any(m.type == 'ARMATURE' and m.object == obj for m in o.modifiers)]


def _hideable(armatures, sources, posed, n_frames):
    """Objects to disable while sampling, and the pointers of the armatures whose world matrix is fixed.
    What follows an armature is hidden only for DEPENDENTS_FROM_FRAMES frames or more: showing a
    subdivided mesh again rebuilds it from scratch (1.7 s for the benchmark's skinned metarig against
    36 ms per frame to keep it evaluated)."""
    needed = {o.original.as_pointer() for o, _ in sources}
    # An armature whose own bones are read (a goal on one of them, or its pose) must be evaluated.
    own_bones = {o.original.as_pointer() for o, bone in sources if bone} | {o.as_pointer() for o in posed}
    hide, once = [], set()
    for arm in armatures:
        if arm.as_pointer() in own_bones or not fixed_transform(arm):
            continue
        once.add(arm.as_pointer())
        for o in [arm] + (_dependents(arm) if n_frames >= DEPENDENTS_FROM_FRAMES else []):
            if (o == arm or o.as_pointer() not in needed) and not o.hide_viewport and o not in hide:
                hide.append(o)
    return hide, once


def _read(depsgraph, sources, fixed, flat):
    """Appends the 16 floats of every matrix read this frame: each source's world matrix, then its
    bone's pose matrix when it has one (rows of a Matrix: 2 µs against 9 for np.array per matrix)."""
    for o, bone in sources:
        if bone is None and o.as_pointer() in fixed:
            continue
        ev = o.evaluated_get(depsgraph)
        for row in ev.matrix_world:
            flat.extend(row)
        if bone:
            for row in ev.pose.bones[bone].matrix:
                flat.extend(row)


def _compose(raw, sources, fixed):
    """(F, len(sources), 4, 4) world matrices from the rows _read gathered, (F, reads, 4, 4)."""
    out = np.empty((len(raw), len(sources), 4, 4))
    r = 0
    for i, (o, bone) in enumerate(sources):
        if bone is None and o.as_pointer() in fixed:
            out[:, i] = fixed[o.as_pointer()]
            continue
        out[:, i] = raw[:, r]
        r += 1
        if bone:
            out[:, i] = out[:, i] @ raw[:, r]
            r += 1
    return out


def _enabled_objects(view_layer):
    """Pointers of the objects whose collections are neither excluded nor disabled in the viewport
    (what the depsgraph evaluates on its own; the eye icon only hides them from drawing)."""
    out, stack = set(), [view_layer.layer_collection]
    while stack:
        lc = stack.pop()
        if lc.exclude or lc.collection.hide_viewport:
            continue
        out.update(o.as_pointer() for o in lc.collection.objects)
        stack.extend(lc.children)
    return out


def _constraint_targets(armatures):
    """Pointers of the objects the armatures' bone constraints point at (muted ones too: their
    relations keep those objects evaluated while the armature is)."""
    out = set()
    for arm in armatures:
        for pb in arm.pose.bones:
            for c in pb.constraints:
                for name in ("target", "pole_target"):
                    o = getattr(c, name, None)
                    if o is not None:
                        out.add(o.as_pointer())
    return out


def _animated_visibility(obj):
    ad = obj.animation_data
    return ad is not None and (any(fc.data_path == "hide_viewport" for fc in ad.drivers)
                               or "hide_viewport" in animated_paths(obj))


def _check_sources(view_layer, sources, armatures, fixed):
    """Which sources the user disabled in the viewport (they are shown while sampling), and whether
    the armatures may be hidden: only when every source is evaluated on its own. A source in a
    disabled or excluded collection, or whose Disable in Viewports is animated, that no constraint
    pulls in is refused, naming it: Blender would not evaluate it, and its matrix would not change."""
    objects = []
    for o, _ in sources:
        if o.as_pointer() not in fixed and o not in objects:
            objects.append(o)
    enabled = _enabled_objects(view_layer)
    pulled = {o.as_pointer() for o in objects if o.as_pointer() not in enabled or _animated_visibility(o)}
    if pulled:
        lost = pulled - _constraint_targets(armatures)
        if lost:
            o = next(o for o in objects if o.as_pointer() in lost)
            why = ("its Disable in Viewports is animated" if _animated_visibility(o) else
                   f"it is in a collection that is excluded or disabled in the viewport of view layer "
                   f"'{view_layer.name}'")
            raise PinvikError(f"'{o.name}' cannot be sampled: {why}, so Blender does not evaluate it "
                              "on every frame")
    return [o for o in objects if o.hide_viewport and not _animated_visibility(o)], not pulled


def sample(scene, frames, sources, armatures=(), poses=(), probe=None, probed_armatures=(), known=None):
    """Generator: steps `scene` through `frames` (F,), yields the fraction done after each frame and
    returns (F, len(sources), 4, 4) world matrices of `sources`, (object, bone name or None) pairs, a
    bone's matrix being object world @ PoseBone.matrix (the bones must exist), and a list with the
    (F, m, 4, 4) PoseBone.matrix of the bones of each (armature, m bone indices) in `poses`.
    `armatures` may be disabled in the viewport as described above. Goals moved only by their own
    F-curves are evaluated from those (fcurve_sampling) and need no sweep; when every source is such
    a goal and no pose is read, no frame is set at all. `probe(depsgraph)`, if given, is called on every
    frame set and returns a list of floats; the (F, m) array of them is returned third (else None). The
    `probed_armatures` it reads stay evaluated (never disabled). `known` maps the pointer of a goal moved
    by its own F-curves to its (F, 4, 4) world matrices on `frames`, when already evaluated."""
    direct, rest, sweep = _split(scene, sources, armatures, poses, probe)
    out = np.empty((len(frames), len(sources), 4, 4))
    posed, probed = [], None
    if sweep:
        out[:, rest], posed, probed = yield from _sweep(scene, frames, [sources[i] for i in rest], armatures, poses,
                                                        probe, probed_armatures)
    else:  # nothing needs a frame set: the rest are armatures whose matrix cannot change
        for i in rest:
            out[:, i] = np.array(sources[i][0].matrix_basis, dtype=np.float64)
    for n, i in enumerate(direct):
        m = known.get(sources[i][0].as_pointer()) if known else None
        out[:, i] = m if m is not None else fcurve_sampling.world_matrices(sources[i][0], frames)
        if not sweep:  # the progress is these then
            yield (n + 1) / len(direct)
    return out, posed, probed


def _split(scene, sources, armatures, poses, probe):
    """The indices of the sources evaluated from their F-curves, of the rest, and whether the rest need
    a frame_set sweep (else they are armatures whose matrix cannot change)."""
    enabled = _enabled_objects(bpy.context.view_layer)
    direct = [i for i, (o, bone) in enumerate(sources)
              if not bone and o not in armatures and fcurve_sampling.direct(o, scene, enabled)]
    taken = set(direct)
    rest = [i for i in range(len(sources)) if i not in taken]
    sweep = bool(poses) or probe is not None or not all(not sources[i][1] and sources[i][0] in armatures and
                                                        fixed_transform(sources[i][0]) for i in rest)
    return direct, rest, sweep


def sets_frames(scene, sources, armatures=(), poses=(), probe=None):
    """Whether sample() with these arguments sets frames (else it evaluates nothing of the scene)."""
    return _split(scene, sources, armatures, poses, probe)[2]


def _sweep(scene, frames, sources, armatures, poses, probe, probed_armatures):
    """sample()'s frame_set sweep over the sources that need one."""
    hide, once = _hideable(armatures, sources, [o for o, _ in poses] + list(probed_armatures), len(frames))
    posed = [np.empty((len(frames), len(idx), 4, 4)) for _, idx in poses]
    buffers = [np.empty(len(o.pose.bones) * 16, dtype=np.float32) for o, _ in poses]
    # Without parent or constraints the world matrix is matrix_basis, current even when not evaluated.
    fixed = {a.as_pointer(): np.array(a.matrix_basis, dtype=np.float64) for a in armatures if a.as_pointer() in once}
    shown, may_hide = _check_sources(bpy.context.view_layer, sources, armatures, fixed)
    flips = []  # what sampling disabled in the viewport; `shown`: what it enabled
    selected = [o for o in hide if o.select_get()]  # disabling an object deselects it
    try:
        for o in shown:
            o.hide_viewport = False
        for o in hide if may_hide else ():
            try:
                o.hide_viewport = True
                flips.append(o)
            except (AttributeError, TypeError, RuntimeError):  # not editable (linked data): stays visible
                pass
        raw, flat, done, probed = None, [], 0, []
        for f, frame in enumerate(frames):
            scene.frame_set(int(frame), subframe=float(frame - int(frame)))
            depsgraph = bpy.context.evaluated_depsgraph_get()
            _read(depsgraph, sources, fixed, flat)
            for (o, idx), buf, out in zip(poses, buffers, posed):
                out[f] = pose_matrices(o, depsgraph, idx, buf)
            if probe is not None:
                probed.append(probe(depsgraph))
            if raw is None:
                raw = np.empty((len(frames), len(flat) // 16, 4, 4))
            if f + 1 - done == CHUNK or f + 1 == len(frames):  # one numpy conversion per chunk of frames
                raw[done:f + 1] = np.reshape(flat, (f + 1 - done,) + raw.shape[1:])
                flat, done = [], f + 1
            yield (f + 1) / len(frames)
    finally:
        for o in flips:
            o.hide_viewport = False
        for o in selected:
            o.select_set(True)
        for o in shown:
            o.hide_viewport = True
    return _compose(raw, sources, fixed), posed, (np.array(probed, dtype=np.float64) if probe is not None else None)
