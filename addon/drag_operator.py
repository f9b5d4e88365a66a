# SPDX-License-Identifier: GPL-3.0-or-later
"""The drag in the viewport: press on a bone (or use the active one), move the mouse, release.

The grabbed point follows the cursor in the view plane at its own depth, keeping the offset it had
from the cursor at the press (the bone does not jump). Ctrl at the press drags the head instead of
the tail. The wheel (or Page Up/Down) lengthens or shortens the chain, as Auto IK's does. Release (or
a click, Enter) confirms, one undo step; Esc or right click puts the pose back exactly. Each mouse
move runs DragSession.step, the code pinvik.api.drag runs; while the mouse rests, a timer lets the
pose settle with more steps towards the same point.
"""
import bpy
from bpy.props import BoolProperty, IntProperty
from bpy_extras import view3d_utils
from mathutils import Vector

from .drag import DragSession
from .errors import PinvikError

# Iterations per stage of each mouse move's solve: a move goes on from where the last one stopped, so a
# few reach a point the mouse moved a little towards; the next moves finish what one leaves.
MOVE_ITERATIONS = 20
# While the mouse rests, the pose goes on settling (the pull towards the start pose, a point reached in
# more than one move's iterations) on a timer, until a step changes nothing or this many steps.
SETTLE_INTERVAL = 0.02
SETTLE_STEPS = 50


def _status(context, text):
    if context.area is not None:
        context.area.header_text_set(text)


class PINVIK_OT_drag(bpy.types.Operator):
    """Drag a bone with IK: its chain follows the mouse and every pinned bone holds (Ctrl at the press:
    drag its head; wheel: chain length; Esc: put the pose back)"""
    bl_idname = "pinvik.drag"
    bl_label = "Drag with IK"
    bl_options = {'REGISTER', 'UNDO', 'BLOCKING'}

    chain: IntProperty(name="Chain Length", default=0, min=0, max=255,
                       description="Most bones the drag turns (0: up to the root, or to the first bone a "
                                   "constraint or driver moves)")
    release_confirm: BoolProperty(name="Confirm on Release", default=False, options={'SKIP_SAVE'},
                                  description="Releasing the mouse button confirms (the tool's press-drag-release)")

    @classmethod
    def poll(cls, context):
        obj = context.object
        return (obj is not None and obj.type == 'ARMATURE' and context.mode == 'POSE'
                and context.region_data is not None)

    def invoke(self, context, event):
        obj = context.object
        mouse = (event.mouse_region_x, event.mouse_region_y)
        if event.type == 'LEFTMOUSE':  # pressed on the viewport: pick as a click does (visibility and all)
            bpy.ops.view3d.select(extend=False, deselect=False, toggle=False, deselect_all=False, location=mouse)
            obj = context.object
        bone = context.active_pose_bone
        if bone is None or bone.id_data != obj:
            self.report({'ERROR'}, "Press on a bone, or make a bone active, to drag it")
            return {'CANCELLED'}
        self._use_tail = not event.ctrl
        self._bone, self._obj = bone.name, obj
        try:
            self._session = DragSession(obj, bone.name, use_tail=self._use_tail, chain=self.chain)
        except PinvikError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self._chain = len(self._session.chain)
        grabbed = Vector(self._session.grabbed)
        on_screen = view3d_utils.location_3d_to_region_2d(context.region, context.region_data, grabbed)
        self._offset = (on_screen - Vector(mouse)) if on_screen is not None else Vector((0.0, 0.0))
        self._depth = grabbed
        self._mouse = Vector(mouse)
        self._report = None
        self._settle = 0
        self._timer = context.window_manager.event_timer_add(SETTLE_INTERVAL, window=context.window)
        context.window_manager.modal_handler_add(self)
        self._header(context)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        try:
            return self._modal(context, event)
        except Exception:  # a bug must not leave a half-done drag behind: the pose goes back, then it shows
            self._session.cancel()
            self._end(context, {'CANCELLED'})
            raise

    def cancel(self, context):
        """Blender ends the drag from outside (a file loaded, the window closed): the pose goes back."""
        try:
            self._session.cancel()
        except ReferenceError:  # the armature is gone already
            pass
        self._end(context, {'CANCELLED'})

    def _modal(self, context, event):
        kind, value = event.type, event.value
        if kind in {'MOUSEMOVE', 'INBETWEEN_MOUSEMOVE'}:
            self._mouse = Vector((event.mouse_region_x, event.mouse_region_y))
            self._settle = 0
            return self._move(context)
        if kind == 'TIMER':
            if self._report is not None and self._report.changed and self._settle < SETTLE_STEPS:
                self._settle += 1
                return self._move(context)
            return {'RUNNING_MODAL'}
        if kind in {'ESC', 'RIGHTMOUSE'} and value == 'PRESS':
            self._session.cancel()
            return self._end(context, {'CANCELLED'})
        if (kind == 'LEFTMOUSE' and value == ('RELEASE' if self.release_confirm else 'PRESS')) or \
                (kind in {'RET', 'NUMPAD_ENTER', 'SPACE'} and value == 'PRESS'):
            moved = self._session.confirm()
            self.report({'INFO'}, f"PinvIK: dragged '{self._bone}', {len(moved)} bone(s) turned" +
                        (f", residual {self._report.residual:.3g}" if self._report else ""))
            return self._end(context, {'FINISHED'})
        if kind in {'WHEELUPMOUSE', 'PAGE_UP', 'WHEELDOWNMOUSE', 'PAGE_DOWN'} and value == 'PRESS':
            longer = kind in {'WHEELDOWNMOUSE', 'PAGE_UP'}  # as Auto IK's chain length in Blender's keymap
            try:
                self._rechain(context, min(self._chain + 1, self._session.longest) if longer
                              else max(1, self._chain - 1))
            except PinvikError as exc:  # the pose is back as it was (the old session was cancelled)
                self.report({'ERROR'}, str(exc))
                return self._end(context, {'CANCELLED'})
            return self._move(context)
        return {'RUNNING_MODAL'}

    def _move(self, context):
        region, rv3d = context.region, context.region_data
        point = view3d_utils.region_2d_to_location_3d(region, rv3d, self._mouse + self._offset, self._depth)
        try:
            self._report = self._session.step(point, MOVE_ITERATIONS)
        except PinvikError as exc:
            self._session.cancel()
            self.report({'ERROR'}, str(exc))
            return self._end(context, {'CANCELLED'})
        self._header(context)
        context.area.tag_redraw()
        return {'RUNNING_MODAL'}

    def _rechain(self, context, chain):
        """A new session of `chain` bones, from the pose the drag started from."""
        if chain == self._chain:
            return
        self._session.cancel()
        context.view_layer.update()  # the new session reads what Blender evaluates above the chain
        self._session = DragSession(self._obj, self._bone, use_tail=self._use_tail, chain=chain)
        self._chain = len(self._session.chain)

    def _header(self, context):
        r = self._report
        held = f", pins held to {max(r.pins.values()):.1e}" if r and r.pins else ""
        miss = f"  residual {r.residual:.2e}{held}" if r else ""
        _status(context, f"PinvIK drag '{self._bone}' ({'tail' if self._use_tail else 'head'}), chain "
                         f"{self._chain}/{self._session.longest}{miss}   Wheel: chain length   "
                         f"Esc/Right click: cancel")

    def _end(self, context, result):
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None
        _status(context, None)
        if context.area is not None:
            context.area.tag_redraw()
        return result


class PINVIK_WT_drag(bpy.types.WorkSpaceTool):
    bl_space_type = 'VIEW_3D'
    bl_context_mode = 'POSE'
    bl_idname = "pinvik.drag_tool"
    bl_label = "PinvIK Drag"
    bl_description = ("Press on a bone and drag: its chain follows, pinned bones hold.\n"
                      "Ctrl: drag the head. Wheel: chain length. Esc: cancel")
    bl_icon = "ops.transform.translate"
    bl_keymap = (("pinvik.drag", {"type": 'LEFTMOUSE', "value": 'PRESS', "any": True},
                  {"properties": [("release_confirm", True)]}),)

    def draw_settings(context, layout, tool):
        obj = context.object
        if obj is not None and obj.type == 'ARMATURE':
            layout.prop(obj.pinvik, "drag_preference")


CLASSES = (PINVIK_OT_drag,)
