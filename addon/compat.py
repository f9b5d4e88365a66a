# SPDX-License-Identifier: GPL-3.0-or-later
"""Every difference between the Blender versions PinvIK supports (3.4, 4.5, 5.0, 5.3) that it touches.

The rest of the add-on asks this module and never checks versions itself. Each fact names the version
that changed it; most were measured here with Debian's Blender 3.4.1 and bpy 4.5.4, 5.0.1 and 5.3.1.
Features are detected through RNA (``"slots" in bpy.types.Action.bl_rna.properties``), not by
comparing version numbers: ``hasattr(bpy.types.Action, "slots")`` is False even where slots exist,
because RNA properties are not class attributes.

Bone selection
    Up to 4.5 selection is stored on the armature's ``Bone`` (``Bone.select``, ``select_head``,
    ``select_tail``; ``PoseBone`` has none). 5.0 moved it to ``PoseBone.select`` and removed
    ``Bone.select``, ``select_head`` and ``select_tail`` (``EditBone`` keeps all three).

Actions
    Up to 4.3 an action holds its F-curves in ``Action.fcurves`` (grouped by ``Action.groups``).
    4.4 added slotted (layered) actions: an object animates with one slot of an action
    (``AnimData.action_slot``) and its curves live in
    ``action.layers[0].strips[0].channelbag(slot).fcurves``; 4.4 and 4.5 still offer
    ``Action.fcurves`` but it sees the first slot only. 5.0 removed ``Action.fcurves`` and
    ``Action.groups``.

Numbers
    From 5.0 mathutils types export the buffer protocol as float32, so ``np.array(Vector(...))`` is
    float32 (float64 before). Ask for ``dtype=np.float64`` wherever precision matters; the add-on
    always does.

Python
    Blender 3.4 (Debian) and 4.2 to 5.0 run Python 3.11; 5.1 and later run Python 3.13, so the
    extension ships a pinvik_core wheel for each (see blender_manifest.toml).
"""
import bpy

_BONE = bpy.types.Bone.bl_rna.properties
_ACTION = bpy.types.Action.bl_rna.properties

# 5.0+: selection lives on the pose bone.
POSE_BONE_SELECTION = "select" not in _BONE
# 4.4+: actions have slots, and curves live in a slot's channelbag.
SLOTTED = "slots" in _ACTION
# Up to 4.5: Action.fcurves exists (on 4.4/4.5 it sees the first slot only).
ACTION_FCURVES = "fcurves" in _ACTION
# 5.0+: Pose Mode hides the pose bone (Bone.hide then hides it in Edit Mode only).
POSE_BONE_HIDE = "hide" in bpy.types.PoseBone.bl_rna.properties
# 4.2+: a window lists the modal operators it runs.
MODAL_OPERATORS = "modal_operators" in bpy.types.Window.bl_rna.properties


def _selectable(obj, name):
    return obj.pose.bones[name] if POSE_BONE_SELECTION else obj.data.bones[name]


def bone_selected(obj, name):
    """Whether the armature object's bone `name` is selected (in Pose Mode's sense)."""
    return _selectable(obj, name).select


def select_bone(obj, name, state=True):
    """Selects or deselects the bone `name` of the armature object, as clicking it in Pose Mode does."""
    item = _selectable(obj, name)
    item.select = state
    if not POSE_BONE_SELECTION:  # 3.4-4.5 keep the head and tail flags beside it
        item.select_head = item.select_tail = state


def selected_bone_names(obj):
    """Names of the armature object's selected bones, in bone order."""
    items = obj.pose.bones if POSE_BONE_SELECTION else obj.data.bones
    return [b.name for b in items if b.select]


def action_slot(anim_data):
    """The slot `anim_data` animates with (4.4+), or None (no slot assigned, or before 4.4)."""
    return anim_data.action_slot if SLOTTED else None


def assign_action(anim_data, action, slot_identifier=None):
    """Assigns `action`; on 4.4+ also its slot with `slot_identifier` (a copy of an action keeps the
    identifiers of its slots), so the object keeps animating with the same channels."""
    anim_data.action = action
    if SLOTTED and slot_identifier is not None:
        anim_data.action_slot = action.slots[slot_identifier]


def new_slot(anim_data, action, id_type, name):
    """Makes a slot of `action` for one ID and assigns it (4.4+)."""
    anim_data.action_slot = action.slots.new(id_type=id_type, name=name)
    return anim_data.action_slot


def channelbags(action, slot):
    """The channelbags of `slot` in every layer and strip of the slotted `action` (read only)."""
    return [bag for layer in action.layers for strip in layer.strips
            for bag in [strip.channelbag(slot)] if bag is not None]


def bone_shown(pose_bone):
    """Whether the armature shows the pose bone in Pose Mode: not hidden (5.0+ hides the pose bone, 3.4-4.5
    the Bone), and in a bone collection shown with all its parents (4.5+; a bone in none is shown) or on
    a visible layer (3.4)."""
    bone = pose_bone.bone
    if pose_bone.hide if POSE_BONE_HIDE else bone.hide:
        return False
    if hasattr(bone, "collections"):
        return not len(bone.collections) or any(c.is_visible_effectively for c in bone.collections)
    return any(a and b for a, b in zip(bone.layers, bone.id_data.layers))


def modal_operator_ids(window_manager):
    """The bl_idname of every modal operator the windows run (4.2+); None when Blender cannot tell."""
    if not MODAL_OPERATORS:
        return None
    return [op.bl_idname for w in window_manager.windows for op in w.modal_operators]
