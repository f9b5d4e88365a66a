"""The shipped .pyi stub describes what the module really exports."""
import ast
import pathlib

import pinvik_core as pk


def test_stub_ships_beside_module_and_covers_public_names():
    stub = pathlib.Path(pk.__file__).with_name("pinvik_core.pyi")
    assert stub.exists()
    tree = ast.parse(stub.read_text())
    stubbed = {n.name for n in tree.body if isinstance(n, (ast.ClassDef, ast.FunctionDef))}
    public = {n for n in dir(pk) if not n.startswith("_")}
    assert public <= stubbed | {"FloatArray", "Vec3Like"}, public - stubbed
    for cls in ("Skeleton", "Target", "Options", "Result", "SequenceResult"):
        node = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls)
        names = {getattr(n, "name", None) or getattr(getattr(n, "target", None), "id", None) for n in node.body}
        real = {n for n in dir(getattr(pk, cls)) if not n.startswith("_")}
        assert real <= names, (cls, real - names)
