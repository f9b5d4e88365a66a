# SPDX-License-Identifier: GPL-3.0-or-later
"""The "PinvIK" sidebar tab of the 3D viewport."""
import bpy

from . import native


class PINVIK_UL_targets(bpy.types.UIList):
    """Targets: enabled, effector bone, goal, last residual."""
    bl_idname = "PINVIK_UL_targets"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.prop(item, "enabled", text="")
        row.label(text=item.bone or "(no bone)", icon='BONE_DATA')
        goal = item.goal.name if item.goal else "(no goal)"
        row.label(text=f"{goal}:{item.goal_bone}" if item.goal_bone else goal, icon='EMPTY_AXIS')
        if item.residual >= 0:
            row.label(text=f"{item.residual:.2e}")


class PINVIK_PT_main(bpy.types.Panel):
    bl_idname = "PINVIK_PT_main"
    bl_label = "PinvIK"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "PinvIK"

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.type == 'ARMATURE'

    def draw(self, context):
        layout = self.layout
        if native.core is None:
            box = layout.box()
            box.alert = True
            box.label(text="Native solver missing", icon='ERROR')
            for line in _wrap(native.ERROR, 40):
                box.label(text=line)
            return
        obj = context.object
        settings = obj.pinvik
        row = layout.row()
        row.template_list("PINVIK_UL_targets", "", settings, "targets", settings, "active_index", rows=4)
        col = row.column(align=True)
        col.operator("pinvik.target_add", icon='ADD', text="")
        col.operator("pinvik.target_remove", icon='REMOVE', text="")
        row = layout.row(align=True)
        row.operator("pinvik.target_add", icon='RESTRICT_SELECT_OFF')
        row.operator("pinvik.targets_from_constraints", icon='CONSTRAINT_BONE')
        if 0 <= settings.active_index < len(settings.targets):
            _draw_target(layout.box(), obj, settings.targets[settings.active_index])
        layout.operator("pinvik.solve", icon='CON_KINEMATIC')
        box = layout.box()
        box.label(text="Solver")
        for prop in ("method", "iterations", "tolerance", "damping", "rest_weight", "insert_keyframes"):
            box.prop(settings, prop)
        layout.label(text=native.STATUS, icon='CHECKMARK')


def _draw_target(box, obj, t):
    box.prop_search(t, "bone", obj.pose, "bones", text="Effector")
    box.prop(t, "goal")
    if t.goal is not None and t.goal.type == 'ARMATURE':
        box.prop_search(t, "goal_bone", t.goal.pose, "bones", text="Goal Bone")
    row = box.row()
    row.prop(t, "use_tail")
    row.prop(t, "use_rotation")
    box.prop(t, "chain_count")
    row = box.row()
    row.prop(t, "weight")
    sub = row.row()
    sub.active = t.use_rotation
    sub.prop(t, "rotation_weight")
    box.prop(t, "pole")
    if t.pole is not None:
        if t.pole.type == 'ARMATURE':
            box.prop_search(t, "pole_bone", t.pole.pose, "bones", text="Pole Bone")
        box.prop(t, "pole_angle")
    if t.residual >= 0:
        box.label(text=f"Last residual: {t.residual:.3g}" +
                  (f", rotation {t.rotation_residual:.3g} rad" if t.use_rotation else ""))


def _wrap(text, width):
    words, lines, line = (text or "").split(), [], ""
    for w in words:
        if len(line) + len(w) + 1 > width:
            lines.append(line)
            line = w
        else:
            line = f"{line} {w}".strip()
    return lines + [line] if line else lines


CLASSES = (PINVIK_UL_targets, PINVIK_PT_main)
