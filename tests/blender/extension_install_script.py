"""Run by test_extension.py in a fresh bpy 4.5 process: installs the extension zip the way Blender's
Install from Disk does, into the user repository under BLENDER_USER_RESOURCES, then uses it. The
pinvik_core on this Python's path is hidden, so the solver must come from the zip's wheel.

    python extension_install_script.py dist/pinvik-0.1.0.zip result.json
"""
import importlib.machinery
import json
import os
import sys


class OnlyTheExtensionsCore:
    """Finds pinvik_core only under Blender's extension directories."""

    def find_spec(self, name, path=None, target=None):
        if name != "pinvik_core":
            return None
        paths = [p for p in sys.path if os.sep + "extensions" + os.sep in p]
        spec = importlib.machinery.PathFinder.find_spec(name, paths)
        if spec is None:
            raise ModuleNotFoundError("pinvik_core is not installed in Blender's extensions", name=name)
        return spec


def main():
    zip_path, out_path = sys.argv[1], sys.argv[2]
    sys.meta_path.insert(0, OnlyTheExtensionsCore())
    import bpy
    result = {"blender": bpy.app.version_string}
    ret = bpy.ops.extensions.package_install_files(filepath=zip_path, repo='user_default', enable_on_install=True)
    result["install"] = sorted(ret)
    result["enabled"] = sorted(m for m in bpy.context.preferences.addons.keys() if m.endswith(".pinvik"))
    mod = sys.modules.get("bl_ext.user_default.pinvik")
    result["registered"] = hasattr(bpy.types, "PINVIK_PT_main") and hasattr(bpy.types.Object, "pinvik")
    if mod is not None:
        result["native_error"] = mod.native.ERROR
        result["native_file"] = getattr(mod.native.core, "__file__", None)
        # A solve through the installed add-on: a two-bone arm reaching an empty.
        data = bpy.data.armatures.new("Arm")
        obj = bpy.data.objects.new("Arm", data)
        bpy.context.scene.collection.objects.link(obj)
        bpy.context.view_layer.objects.active = obj
        bpy.ops.object.mode_set(mode='EDIT')
        upper = data.edit_bones.new("Upper")
        upper.head, upper.tail = (0, 0, 0), (0, 0.05, 1)
        lower = data.edit_bones.new("Lower")
        lower.head, lower.tail, lower.parent, lower.use_connect = (0, 0.05, 1), (0, 0, 2), upper, True
        bpy.ops.object.mode_set(mode='POSE')
        goal = bpy.data.objects.new("Goal", None)
        goal.location = (0.6, 0.3, 1.4)
        bpy.context.scene.collection.objects.link(goal)
        t = obj.pinvik.targets.add()
        t.bone, t.goal = "Lower", goal
        report = mod.api.solve(obj)
        result["residual"] = float(max(report.residuals))
    with open(out_path, "w") as f:
        json.dump(result, f, indent=1)
    sys.stdout.flush()
    os._exit(0)  # bpy 4.5 as a module can hang in its exit handlers


if __name__ == "__main__":
    main()
