# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: thin wrappers over api and targets that turn PinvikError into a report."""
import sys
import time

import bpy
from bpy.props import BoolProperty, EnumProperty, IntProperty

from . import api, bake, compat, pins, targets
from .errors import PinvikError


def _armature(context):
    obj = context.object
    return obj if obj is not None and obj.type == 'ARMATURE' else None


class _ArmatureOperator(bpy.types.Operator):
    @classmethod
    def poll(cls, context):
        return _armature(context) is not None

    def execute(self, context):
        try:
            return self.run(context, _armature(context))
        except PinvikError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}


class PINVIK_OT_solve(_ArmatureOperator):
    """Solve the pose for the enabled targets of the selected bones (all enabled targets when no bone is
    selected) at the current frame"""
    bl_idname = "pinvik.solve"
    bl_label = "Solve"
    bl_options = {'REGISTER', 'UNDO'}

    def run(self, context, obj):
        chosen = api.enabled_targets(obj, selected_only=True)
        if not chosen and api.enabled_targets(obj):
            raise PinvikError(f"None of the bones selected in '{obj.name}' is the effector of an enabled target; "
                              "select effector bones, or deselect all to solve every enabled target")
        report = api.solve(obj, chosen)
        worst = max(report.residuals) if len(report.residuals) else 0.0
        missed = [t.bone for t, ok in zip(report.targets, report.target_converged) if not ok]
        level = {'INFO'} if report.converged else {'WARNING'}
        self.report(level, f"PinvIK: {len(report.targets)} target(s), {report.iterations} iterations, "
                           f"largest residual {worst:.3g}" + (f"; not reached: {', '.join(missed)}" if missed else ""))
        return {'FINISHED'}


class PINVIK_OT_target_add(_ArmatureOperator):
    """Add a target: the active pose bone is the effector, the other selected object or bone the goal"""
    bl_idname = "pinvik.target_add"
    bl_label = "Add from Selection"
    bl_options = {'REGISTER', 'UNDO'}

    def run(self, context, obj):
        targets.add_from_selection(context, obj)
        return {'FINISHED'}


class PINVIK_OT_targets_from_constraints(_ArmatureOperator):
    """Fill the target list from the armature's IK constraints (target, chain length, tail, weights,
    rotation, pole)"""
    bl_idname = "pinvik.targets_from_constraints"
    bl_label = "From IK Constraints"
    bl_options = {'REGISTER', 'UNDO'}

    def run(self, context, obj):
        n, off = targets.from_constraints(obj)
        self.report({'INFO'}, f"PinvIK: {n} target(s) read from IK constraints" +
                    (f"; {len(off)} left disabled, as their constraints do not act now: {', '.join(off)}"
                     if off else ""))
        return {'FINISHED'}


class PINVIK_OT_target_remove(_ArmatureOperator):
    """Remove the active target from the list"""
    bl_idname = "pinvik.target_remove"
    bl_label = "Remove Target"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        obj = _armature(context)
        return obj is not None and 0 <= obj.pinvik.active_index < len(obj.pinvik.targets)

    def run(self, context, obj):
        settings = obj.pinvik
        settings.targets.remove(settings.active_index)
        settings.active_index = min(settings.active_index, len(settings.targets) - 1)
        return {'FINISHED'}


class PINVIK_OT_bake(_ArmatureOperator):
    """Bake the targets of every selected armature over a frame range into keys (one native solve per
    armature)"""
    bl_idname = "pinvik.bake"
    bl_label = "Bake"
    bl_options = {'REGISTER', 'UNDO'}

    frame_start: IntProperty(name="Start", default=1, description="First frame to bake")
    frame_end: IntProperty(name="End", default=250, description="Last frame to bake")
    step: IntProperty(name="Step", default=1, min=1, description="Bake every this many frames")
    source: EnumProperty(name="Source", default='targets', description="What to bake",
                         items=[('targets', "PinvIK Targets", "The enabled targets of the PinvIK list"),
                                ('constraints', "IK Constraints", "The armature's enabled IK constraints")])
    new_action: BoolProperty(name="New Action", default=True,
                             description="Key a copy of the current action; the original stays as it was")
    after: EnumProperty(name="Constraints After", default='keep',
                        description="What to do with the baked IK constraints afterwards",
                        items=[('keep', "Keep", "Leave them as they were"), ('mute', "Mute", "Mute them"),
                               ('remove', "Remove", "Delete them")])

    def invoke(self, context, event):
        self.frame_start, self.frame_end = context.scene.frame_start, context.scene.frame_end
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        """In a window: runs modal (status-bar percentage, Esc cancels); headless: all at once."""
        if bpy.app.background or context.window is None:
            return super().execute(context)
        self._steps = bake.bake_steps(self._armatures(context), self.frame_start, self.frame_end, self.step,
                                      source=self.source, new_action=self.new_action, after=self.after)
        self._timer = context.window_manager.event_timer_add(0.01, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type == 'ESC':
            self._steps.close()  # restores constraints and frame; nothing is written
            self.report({'WARNING'}, "PinvIK: bake cancelled; nothing was written")
            return self._finish(context, {'CANCELLED'})
        if event.type != 'TIMER':
            return {'RUNNING_MODAL'}
        try:
            started = time.perf_counter()
            while time.perf_counter() - started < 0.05:  # about 20 updates a second
                fraction = next(self._steps)
                context.workspace.status_text_set(f"PinvIK: baking {100 * fraction:.0f}%  (Esc cancels)")
        except StopIteration as done:
            self._summary(done.value)
            return self._finish(context, {'FINISHED'})
        except PinvikError as exc:
            self.report({'ERROR'}, str(exc))
            return self._finish(context, {'CANCELLED'})
        return {'RUNNING_MODAL'}

    def _finish(self, context, result):
        context.window_manager.event_timer_remove(self._timer)
        context.workspace.status_text_set(None)
        return result

    @staticmethod
    def _armatures(context):
        return [o for o in context.selected_objects if o.type == 'ARMATURE'] or [_armature(context)]

    def run(self, context, obj):
        reports = bake.bake(self._armatures(context), self.frame_start, self.frame_end, self.step,
                            source=self.source, new_action=self.new_action, after=self.after,
                            progress=lambda f: print(f"\rpinvik: baking {100 * f:.0f}%", end="", file=sys.stderr))
        print(file=sys.stderr)
        self._summary(reports)
        return {'FINISHED'}

    def _summary(self, reports):
        frames = sum(len(r.frames) for r in reports)
        worst = max(float(r.residuals.max()) for r in reports)
        self.report({'INFO'}, f"PinvIK: baked {len(reports)} armature(s), {frames} frames, "
                              f"largest residual {worst:.3g}")


class PINVIK_OT_pin_toggle(_ArmatureOperator):
    """Pin the selected bones (the active one when none is selected), or unpin them when all are pinned:
    a pinned bone's tail stays where it is while other bones are dragged"""
    bl_idname = "pinvik.pin_toggle"
    bl_label = "Pin / Unpin"
    bl_options = {'REGISTER', 'UNDO'}

    rotation: BoolProperty(name="Rotation Too", default=False, description="Also hold the pinned bones' rotation")

    def run(self, context, obj):
        names = compat.selected_bone_names(obj) or ([context.active_pose_bone.name]
                                                     if context.active_pose_bone is not None else [])
        if not names:
            raise PinvikError(f"Select the bones of '{obj.name}' to pin (or make one active)")
        state = not all(obj.pose.bones[n].pinvik_pin.pinned for n in names)
        for n in names:  # a bone already pinned keeps its pin as it is (its rotation held or not)
            pin = obj.pose.bones[n].pinvik_pin
            pins.set_pin(obj, n, state, state and (self.rotation or (pin.pinned and pin.rotation)))
        self.report({'INFO'}, f"PinvIK: {'pinned' if state else 'unpinned'} {', '.join(names)}")
        return {'FINISHED'}


class PINVIK_OT_unpin_all(_ArmatureOperator):
    """Unpin every bone of the armature"""
    bl_idname = "pinvik.unpin_all"
    bl_label = "Unpin All"
    bl_options = {'REGISTER', 'UNDO'}

    def run(self, context, obj):
        self.report({'INFO'}, f"PinvIK: unpinned {api.unpin_all(obj)} bone(s)")
        return {'FINISHED'}


CLASSES = (PINVIK_OT_pin_toggle, PINVIK_OT_unpin_all, PINVIK_OT_solve, PINVIK_OT_bake, PINVIK_OT_target_add, PINVIK_OT_targets_from_constraints, PINVIK_OT_target_remove)
