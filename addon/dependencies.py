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


def follows(obj, bone_name, moving, seen=None):
    """The bone in `moving` that the bone follows (itself, an ancestor, or what a constraint of either
    points at in the same armature), or None."""
    seen = set() if seen is None else seen
    pb = obj.pose.bones.get(bone_name)
    while pb is not None and pb.name not in seen:
        seen.add(pb.name)
        if pb.name in moving:
            return pb.name
        for con in pb.constraints:
            sub = getattr(con, "subtarget", "")
            if acts(con) and getattr(con, "target", None) == obj and sub:
                hit = follows(obj, sub, moving, seen)
                if hit:
                    return hit
        pb = pb.parent
    return None


def check_goal(obj, goal, goal_bone, moving, what):
    """Refuses a goal (or pole) that follows a bone in `moving` (names) of the armature `obj`: the goal
    would move with the chain it pulls. Follows the goal's parents and constraint targets."""
    seen = set()
    item, bone = goal, goal_bone
    while item is not None and item.as_pointer() not in seen:
        seen.add(item.as_pointer())
        hit = None
        if item == obj and bone:
            hit = follows(obj, bone, moving)
        for con in item.constraints if item != obj else ():
            if acts(con) and getattr(con, "target", None) == obj and getattr(con, "subtarget", ""):
                hit = hit or follows(obj, con.subtarget, moving)
        if hit:
            raise PinvikError(f"{what}: the goal '{goal.name}'{f' bone {goal_bone!r}' if goal_bone else ''} "
                              f"follows the bone '{hit}' that PinvIK moves for it (a dependency cycle); give it "
                              "a goal that does not move with the chain")
        parent = item.parent
        bone = item.parent_bone if parent == obj and item.parent_type == 'BONE' else ""
        item = parent
