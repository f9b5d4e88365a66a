# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on's shortcuts and its toolbar tool (Pose Mode).

Shift+Alt+G drags the active bone (confirm with a click or Enter), Shift+Alt+P pins or unpins the
selected bones; neither combination has a meaning in Blender's default Pose Mode or 3D View keymaps
(checked on 3.4's default keyconfig). The "PinvIK Drag" tool drags whatever bone the press lands on.
"""
import bpy

from .drag_operator import PINVIK_WT_drag

_ITEMS = (("pinvik.drag", 'G'), ("pinvik.pin_toggle", 'P'))
_registered = []


def register():
    kc = bpy.context.window_manager.keyconfigs.addon
    if kc is not None:  # None when Blender runs without a window manager's key configurations
        km = kc.keymaps.new(name="Pose", space_type='EMPTY')
        for idname, key in _ITEMS:
            _registered.append((km, km.keymap_items.new(idname, key, 'PRESS', shift=True, alt=True)))
    try:
        bpy.utils.register_tool(PINVIK_WT_drag, after={"builtin.transform"}, separator=True, group=False)
        _registered.append((None, PINVIK_WT_drag))
    except Exception as exc:  # a Blender without the tool system (none known); the operators still work
        print(f"PinvIK: the drag tool is not in the toolbar here: {exc}")


def unregister():
    for km, item in reversed(_registered):
        if km is None:
            bpy.utils.unregister_tool(item)
        else:
            km.keymap_items.remove(item)
    _registered.clear()
