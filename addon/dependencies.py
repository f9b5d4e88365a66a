# SPDX-License-Identifier: GPL-3.0-or-later
"""What else moves the bones PinvIK solves, or makes a goal follow them: refused by name.

PinvIK writes rotations into the chain bones' channels; Blender then evaluates the armature. Anything
that acts on a chain bone after those channels (a constraint, a driver on its rotation, another IK
whose chain crosses it) would change what Blender shows, and a goal that follows a chain bone moves
as the chain moves (a cycle). Either way the residual PinvIK reports would not be what Blender shows,
so such setups are refused before anything is written, with the bone and what acts on it.
"""
import re

from .errors import PinvikError

_ROTATION = ("rotation_quaternion", "rotation_euler", "rotation_axis_angle", "rotation_mode")
_BONE_PATH = re.compile(r'^pose\.bones\["((?:[^"\\]|\\.)*)"\]\.(.+)$')


def _unescape(name):
    return re.sub(r'\\(.)', r'\1', name)


_LIMIT_FLAGS = {
    'LIMIT_ROTATION': [f"use_limit_{a}" for a in "xyz"],
    'LIMIT_LOCATION': [f"use_{m}_{a}" for m in ("min", "max") for a in "xyz"],
    'LIMIT_SCALE': [f"use_{m}_{a}" for m in ("min", "max") for a in "xyz"],
}


def acts(con):
    """Whether Blender applies the constraint: not muted, some influence, valid (a Copy Rotation
    without a target is not), and for a Limit constraint at least one limit switched on."""
    if con.mute or not con.influence > 0 or not con.is_valid:
        return False
    flags = _LIMIT_FLAGS.get(con.type)
    return flags is None or any(getattr(con, f) for f in flags)


def _ik_chain(pb, con):
    """Names of the bones an IK or Spline IK constraint on `pb` moves."""
    count = con.chain_count
    if con.type == 'IK' and not con.use_tail:
        pb = pb.parent  # without the tail the bone itself is not part of the chain
    out = []
    while pb is not None and (count == 0 or len(out) < count):
        out.append(pb.name)
        pb = pb.parent
    return out


def _bone_props(paths):
    """(bone name, property path) of the data paths that address a pose bone."""
    return [(_unescape(m.group(1)), m.group(2)) for m in map(_BONE_PATH.match, paths) if m]


def _driven(obj):
    """(bone name, property path) of every driver on the armature object's pose bones."""
    ad = obj.animation_data
    return _bone_props(fc.data_path for fc in (ad.drivers if ad is not None else ()))


def _keyed(obj):
    """(bone name, property path) of every F-curve of the armature object's action on its pose bones."""
    from .keyframes import animated_paths  # bpy-side module; dependencies stays importable without it
    return _bone_props(animated_paths(obj))


_SWITCH = re.compile(r'constraints\["((?:[^"\\]|\\.)*)"\]\.(mute|influence|enabled)$')


def switches(obj):
    """{(bone name, constraint name): {"mute", "influence", ...}}: the constraints whose mute, influence
    or enabled flag a driver (Rigify's pole switch) or keys set, so that they may act on some frames only."""
    out = {}
    for name, prop in _driven(obj) + _keyed(obj):
        m = _SWITCH.match(prop)
        if m:
            out.setdefault((name, _unescape(m.group(1))), set()).add(m.group(2))
    return out


def check_chains(obj, solved, replaced, frame_only=False):
    """Refuses when something besides PinvIK acts on a bone in `solved` (names of the chain bones and
    effector bones). `replaced`: (bone name, constraint name) of the IK constraints the targets stand
    in for; they are muted while PinvIK samples and are not counted. With `frame_only` (a solve of the
    current frame), a driver that switches a constraint which does not act now is not counted either:
    it changes nothing on this frame."""
    for _, message, _ in overridden(obj, solved, replaced, frame_only):
        raise PinvikError(message)


def overridden(obj, names, replaced=(), frame_only=True):
    """(bone name, why, what) for each bone in `names` on which something besides PinvIK acts, in the
    order check_chains reports them (a bone may come more than once); `what` is the constraint's type,
    or 'DRIVER', 'SWITCH' or 'IK_CHAIN'."""
    solved = set(names)
    pose_bones = obj.pose.bones
    for name in sorted(solved):
        for con in pose_bones[name].constraints:  # IK and Spline IK: by the chains they cross, below
            if con.type not in ('IK', 'SPLINE_IK') and (name, con.name) not in replaced and acts(con):
                yield name, (f"Bone '{name}' of '{obj.name}' has the constraint '{con.name}' ({con.type}), "
                             "which would override PinvIK's pose; mute it or take the bone out of the chain"), con.type
    for name, prop in _driven(obj):
        if name in solved and prop.startswith(_ROTATION):
            yield name, (f"Bone '{name}' of '{obj.name}' has a driver on {prop}, which would override "
                         "PinvIK's rotation; remove the driver or take the bone out of the chain"), 'DRIVER'
    for who, found in (("a driver switches", _driven(obj)), ("keys switch", _keyed(obj))):
        for name, prop in found:
            con = _SWITCH.match(prop)
            if not con or name not in solved or (name, _unescape(con.group(1))) in replaced:
                continue
            switched = pose_bones[name].constraints.get(_unescape(con.group(1)))
            if frame_only and (switched is None or not acts(switched)):
                continue  # changes nothing on this frame
            hint = ("; bake from the IK constraints (source 'constraints') to follow the switch frame by frame"
                    if switched is not None and switched.type == 'IK' else "")
            yield name, (f"Bone '{name}' of '{obj.name}': {who} its constraint '{_unescape(con.group(1))}' "
                         f"({con.group(2)}), which would then override PinvIK's pose{hint}"), 'SWITCH'
    for pb in pose_bones:
        for con in pb.constraints:
            if con.type not in ('IK', 'SPLINE_IK') or (pb.name, con.name) in replaced or not acts(con):
                continue
            for crossed in sorted(solved.intersection(_ik_chain(pb, con))):
                yield crossed, (f"Bone '{crossed}' of '{obj.name}' is in the chain of the active "
                                f"{con.type} constraint '{con.name}' on '{pb.name}', which would solve it again; "
                                "mute that constraint or shorten one of the chains"), 'IK_CHAIN'


def _reads(constraints, turn_only):
    """(object, bone name or "") pairs the acting `constraints` read: each one's target (and subtarget),
    its pole, or an Armature constraint's targets; with `turn_only` (what they follow only turns) not
    what a Copy Scale reads."""
    out = []
    for con in constraints:
        if not acts(con) or (turn_only and con.type == 'COPY_SCALE'):
            continue
        out += [(t.target, t.subtarget) for t in getattr(con, "targets", ())]
        for attr, sub in (("target", "subtarget"), ("pole_target", "pole_subtarget")):
            item = getattr(con, attr, None)
            if item is not None:
                out.append((item, getattr(con, sub, "") or ""))
    return out


def driver_index(ad):
    """{bone name, or "" off the bones: [driver F-curves]} of the animation data `ad` (None: none), by the
    bone their data path addresses; what they read is taken only for the bones looked at (_reads_of)."""
    out = {}
    for fc in ad.drivers if ad is not None else ():
        m = _BONE_PATH.match(fc.data_path)
        out.setdefault(_unescape(m.group(1)) if m else "", []).append(fc)
    return out


def _reads_of(fcurves):
    """(object, bone name or "") pairs the drivers `fcurves` read: a bone's transforms, a property path
    into a bone (pose.bones["X"]...), or an object."""
    out = []
    for fc in fcurves:
        for var in fc.driver.variables:
            for t in var.targets:
                if t.id is None or not hasattr(t.id, "matrix_world"):
                    continue  # not an object (a material, the scene...): nothing a drag moves
                bone = getattr(t, "bone_target", "") if var.type != 'SINGLE_PROP' else ""
                path = _BONE_PATH.match(t.data_path or "") if var.type == 'SINGLE_PROP' else None
                out.append((t.id, bone or (_unescape(path.group(1)) if path else "")))
    return out


def _object_follows(obj, item, bone, moving, seen, turn_only, drivers=None):
    """The bone in `moving` that the object `item` (the bone `bone` when it is the armature `obj`)
    follows through its parents, constraints and drivers, or None."""
    while item is not None:
        if item == obj:
            return follows(obj, bone, moving, seen, turn_only, drivers) if bone else None
        if item.as_pointer() in seen:
            return None
        seen.add(item.as_pointer())
        reads = _reads(item.constraints, turn_only) + _reads_of(item.animation_data.drivers if item.animation_data else ())
        for other, sub in reads:
            hit = _object_follows(obj, other, sub, moving, seen, turn_only, drivers)
            if hit:
                return hit
        parent = item.parent
        bone = item.parent_bone if parent == obj and item.parent_type == 'BONE' else ""
        item = parent
    return None


def follows(obj, bone_name, moving, seen=None, turn_only=False, drivers=None):
    """The bone in `moving` (names of the armature `obj`'s bones) that the bone follows: itself, an
    ancestor, or what a constraint or driver of either reads (a bone, or an object and what it follows
    in turn); or None. `turn_only`: the bones in `moving` only turn (a drag), so what copies their scale
    does not follow them. `drivers`: the armature's driver_index, when several bones are looked at."""
    seen = set() if seen is None else seen
    drivers = driver_index(obj.animation_data) if drivers is None else drivers
    pb = obj.pose.bones.get(bone_name)
    while pb is not None and pb.name not in seen:
        seen.add(pb.name)
        if pb.name in moving:
            return pb.name
        reads = _reads(pb.constraints, turn_only) + _reads_of(drivers.get(pb.name, ()))
        for other, sub in reads:
            hit = _object_follows(obj, other, sub, moving, seen, turn_only, drivers)
            if hit:
                return hit
        pb = pb.parent
    return None


def check_goal(obj, goal, goal_bone, moving, what):
    """Refuses a goal (or pole) that follows a bone in `moving` (names) of the armature `obj`: the goal
    would move with the chain it pulls. Follows the goal's parents, constraint targets and drivers."""
    hit = _object_follows(obj, goal, goal_bone, moving, set(), False)
    if hit:
        raise PinvikError(f"{what}: the goal '{goal.name}'{f' bone {goal_bone!r}' if goal_bone else ''} "
                          f"follows the bone '{hit}' that PinvIK moves for it (a dependency cycle); give it "
                          "a goal that does not move with the chain")
