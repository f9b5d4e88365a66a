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
        goal = item.goal.name if item.goal else "(no goal)"
        goal = f"{goal}:{item.goal_bone}" if item.goal_bone else goal
        row.label(text=f"{item.bone or '(no bone)'} \u2192 {goal}", icon='BONE_DATA')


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
            ui = context.preferences.system.ui_scale
            for line in _wrap(native.ERROR, max(16, int((context.region.width - 60 * ui) / (7 * ui)))):
                box.label(text=line)
            return
        obj = context.object
        settings = obj.pinvik
        row = layout.row()
        row.template_list("PINVIK_UL_targets", "", settings, "targets", settings, "active_index", rows=4)
        col = row.column(align=True)
        col.operator("pinvik.target_add", icon='ADD', text="")
        col.operator("pinvik.target_remove", icon='REMOVE', text="")
        col = layout.column(align=True)
        col.operator("pinvik.target_add", icon='RESTRICT_SELECT_OFF')
        col.operator("pinvik.targets_from_constraints", icon='CONSTRAINT_BONE')
        if 0 <= settings.active_index < len(settings.targets):
            _draw_target(layout.box(), obj, settings.targets[settings.active_index])
        layout.operator("pinvik.solve", icon='CON_KINEMATIC')
        layout.operator("pinvik.bake", icon='ACTION')
        layout.prop(settings, "bake_start", text="From")  # under Bake: where its frames start
        solved = [t for t in settings.targets if t.residual >= 0]
        if solved:
            box = layout.box()
            box.label(text="Last residuals")
            col = box.column(align=True)
            for t in solved:
                col.label(text=f"{t.bone}: {t.residual:.2e}")
        box = layout.box()
        box.label(text="Solver")
        box.prop(settings, "method", text="")
        for prop in ("iterations", "tolerance", "damping", "rest_weight", "restarts", "insert_keyframes"):
            box.prop(settings, prop)
        layout.label(text=native.STATUS, icon='CHECKMARK')


def _draw_target(box, obj, t):
    split = box.split(factor=0.3)
    split.label(text="Effector")
    split.prop_search(t, "bone", obj.pose, "bones", text="")
    split = box.split(factor=0.3)
    split.label(text="Goal")
    split.prop(t, "goal", text="")
    if t.goal is not None and t.goal.type == 'ARMATURE':
        box.prop_search(t, "goal_bone", t.goal.pose, "bones", text="Goal Bone")
    row = box.row()
    row.prop(t, "use_tail")
    row.prop(t, "use_rotation")
    box.prop(t, "chain_count")
    box.prop(t, "weight")
    sub = box.row()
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


class PINVIK_PT_posing(bpy.types.Panel):
    """Drag and pins: what Pose Mode's live posing needs at hand."""
    bl_idname = "PINVIK_PT_posing"
    bl_label = "Drag and Pins"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "PinvIK"
    bl_parent_id = "PINVIK_PT_main"

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.type == 'ARMATURE' and native.core is not None

    def draw(self, context):
        layout = self.layout
        obj = context.object
        pb = context.active_pose_bone if context.mode == 'POSE' else None
        if pb is not None and pb.id_data == obj:
            row = layout.row(align=True)
            row.prop(pb.pinvik_pin, "pinned", text=f"Pin '{pb.name}'", icon='PINNED' if pb.pinvik_pin.pinned
                     else 'UNPINNED', toggle=True)
            sub = row.row(align=True)
            sub.active = pb.pinvik_pin.pinned
            sub.prop(pb.pinvik_pin, "rotation", text="", icon='ORIENTATION_GIMBAL', toggle=True)
        else:
            layout.label(text="Pose Mode: the active bone can be pinned")
        row = layout.row(align=True)
        row.operator("pinvik.pin_toggle", icon='PINNED', text="Pin Selected")
        pinned = sum(p.pinvik_pin.pinned for p in obj.pose.bones) if obj.pose else 0
        row.operator("pinvik.unpin_all", icon='X', text=f"Unpin All ({pinned})")
        layout.prop(obj.pinvik, "drag_preference")
        layout.prop(obj.pinvik, "live_goals")
        col = layout.column(align=True)
        col.scale_y = 0.8
        col.label(text="Drag: the PinvIK Drag tool in the toolbar,")
        col.label(text="or Shift+Alt+G; pin: Shift+Alt+P")


def _wrap(text, width):
    words, lines, line = (text or "").split(), [], ""
    for w in words:
        if len(line) + len(w) + 1 > width:
            lines.append(line)
            line = w
        else:
            line = f"{line} {w}".strip()
    return lines + [line] if line else lines


CLASSES = (PINVIK_UL_targets, PINVIK_PT_main, PINVIK_PT_posing)
