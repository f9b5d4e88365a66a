# SPDX-License-Identifier: GPL-3.0-or-later
"""Filling the target list: from the selection, or from the armature's IK constraints."""
from dataclasses import dataclass

from .dependencies import acts, switches
from .errors import PinvikError


def add_from_selection(context, obj):
    """Active pose bone = effector; goal = another selected object, else another selected bone."""
    active = context.active_pose_bone
    if active is None or active.id_data != obj:
        raise PinvikError(f"Select the effector bone of '{obj.name}' in Pose Mode (it must be the active bone)")
    others = [o for o in context.selected_objects if o != obj]
    bones = [pb for pb in (context.selected_pose_bones or []) if pb != active and pb.id_data == obj]
    if others:
        goal, goal_bone = others[0], ""
    elif bones:
        goal, goal_bone = obj, bones[0].name
    else:
        raise PinvikError("Select a goal too: another object, or another bone of the armature")
    t = obj.pinvik.targets.add()
    t.bone, t.goal, t.goal_bone = active.name, goal, goal_bone
    t.chain_count = 2 if active.parent else 1
    obj.pinvik.active_index = len(obj.pinvik.targets) - 1
    return t


@dataclass
class TargetSpec:
    """A target read from an IK constraint, with the fields of the target list's items."""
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


def _bone_of(obj, name):
    return name if obj is not None and obj.type == 'ARMATURE' else ""


def constraint_targets(obj, include_muted=False, include_switched=False):
    """(TargetSpec, constraint) for each IK constraint with a target that acts on the current frame (a
    driver on its mute or influence, as Rigify's pole switch has, has written its value by the time a
    script or button reads it); with `include_switched` also those a driver switches (a bake decides
    frame by frame), with `include_muted` all of them. Blender's chain_count counts from the tip;
    without the tail the tip is the parent (the bone's head is the effector), one more bone for us."""
    out = []
    switched = switches(obj) if include_switched else {}
    for pb in obj.pose.bones:
        for con in pb.constraints:
            if con.type != 'IK' or con.target is None or \
                    not (acts(con) or include_muted or (pb.name, con.name) in switched):
                continue
            out.append((TargetSpec(
                bone=pb.name, goal=con.target, goal_bone=_bone_of(con.target, con.subtarget),
                use_tail=con.use_tail, use_rotation=con.use_rotation, weight=con.weight,
                rotation_weight=con.orient_weight,
                chain_count=con.chain_count + (0 if con.use_tail or con.chain_count == 0 else 1),
                pole=con.pole_target, pole_bone=_bone_of(con.pole_target, con.pole_subtarget),
                pole_angle=con.pole_angle, constraint=con.name), con))
    return out


def from_constraints(obj):
    """One list item per IK constraint (updating the item already read from that constraint), enabled
    when the constraint acts on the current frame. Returns (items read, "bone: constraint (why)" of each
    one left disabled)."""
    existing = {(t.bone, t.constraint): t for t in obj.pinvik.targets if t.constraint}
    specs = constraint_targets(obj, include_muted=True)
    off = []
    for spec, con in specs:
        t = existing.get((spec.bone, spec.constraint)) or obj.pinvik.targets.add()
        for name in TargetSpec.__dataclass_fields__:
            setattr(t, name, getattr(spec, name))
        t.enabled = acts(con)
        if not t.enabled:
            why = "muted" if con.mute else "influence 0" if not con.influence > 0 else "not valid"
            off.append(f"{spec.bone}: {con.name} ({why})")
    return len(specs), off
