# SPDX-License-Identifier: GPL-3.0-or-later
"""Filling the target list: from the selection, or from the armature's IK constraints."""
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


def from_constraints(obj):
    """One target per IK constraint (updating the target already read from that constraint)."""
    existing = {(t.bone, t.constraint): t for t in obj.pinvik.targets if t.constraint}
    count = 0
    for pb in obj.pose.bones:
        for con in pb.constraints:
            if con.type != 'IK' or con.target is None:
                continue
            t = existing.get((pb.name, con.name)) or obj.pinvik.targets.add()
            t.bone, t.constraint = pb.name, con.name
            t.goal, t.goal_bone = con.target, con.subtarget if con.target.type == 'ARMATURE' else ""
            # Blender's chain_count counts from the tip; without the tail the tip is the parent
            # (the bone's head is the effector), which our chain counts as one more bone.
            t.use_tail = con.use_tail
            t.chain_count = con.chain_count + (0 if con.use_tail or con.chain_count == 0 else 1)
            t.weight = con.weight
            t.use_rotation, t.rotation_weight = con.use_rotation, con.orient_weight
            t.pole = con.pole_target
            t.pole_bone = con.pole_subtarget if con.pole_target is not None and con.pole_target.type == 'ARMATURE' else ""
            t.pole_angle = con.pole_angle
            t.enabled = not con.mute
            count += 1
    return count
