"""Blender's side of tests/test_blender.py, run as ``python blender_driver.py PLAN.json``.

bpy (Blender as a Python module) is imported once per process and prints to
the process's streams, so the tests run it here, in a process of its own: it
installs and enables the add-on's zip as an extension, runs each case of the
plan (a mesh imported with Blender's importer, the operator run on it from a
script, what it made read back) and prints one line ``RESULT <json>``.
"""

from __future__ import annotations

import json
import math
import sys
import traceback

import bpy
import numpy as np

ADDON = "bl_ext.user_default.meshseg"


def clear_scene() -> None:
    """An empty scene: no objects, meshes, materials or collections."""
    if bpy.context.object is not None and bpy.context.object.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    for datablocks in (bpy.data.objects, bpy.data.meshes, bpy.data.materials):
        for block in list(datablocks):
            datablocks.remove(block)
    for collection in list(bpy.data.collections):
        bpy.data.collections.remove(collection)


def face_ints(mesh, name: str) -> list[int]:
    values = np.zeros(len(mesh.polygons), dtype=np.int32)
    mesh.attributes[name].data.foreach_get("value", values)
    return values.tolist()


def area_center(mesh) -> list[float]:
    n = len(mesh.polygons)
    area, center = np.zeros(n), np.zeros(n * 3)
    mesh.polygons.foreach_get("area", area)
    mesh.polygons.foreach_get("center", center)
    return ((center.reshape(-1, 3) * area[:, None]).sum(axis=0) / area.sum()).tolist()


def matrix(obj) -> list[list[float]]:
    return [list(row) for row in obj.matrix_world]


def import_mesh(case: dict):
    path = case["mesh"]
    if path.endswith(".ply"):
        bpy.ops.wm.ply_import(filepath=path)
    else:
        bpy.ops.wm.obj_import(filepath=path, forward_axis="Y", up_axis="Z")
    obj = bpy.context.active_object
    if case.get("quads"):
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.mesh.tris_convert_to_quads()
        bpy.ops.object.mode_set(mode="OBJECT")
    if case.get("export_ply"):  # the mesh as Blender writes it, for the command line
        bpy.ops.wm.ply_export(
            filepath=case["export_ply"],
            ascii_format=True,
            export_normals=False,
            export_uv=False,
            export_colors="NONE",
            export_attributes=False,
            apply_modifiers=False,
            forward_axis="Y",
            up_axis="Z",
        )
    if "transform" in case:
        t = case["transform"]
        obj.location = t["location"]
        obj.rotation_euler = [math.radians(a) for a in t["rotation_degrees"]]
        obj.scale = t["scale"]
        bpy.context.view_layer.update()
    return obj


def describe(source_name: str) -> dict:
    """What a run left in the file."""
    source = bpy.data.objects[source_name]
    mesh = source.data
    out: dict = {
        "faces": len(mesh.polygons),
        "polygon_sizes": sorted({p.loop_total for p in mesh.polygons}),
        "attributes": sorted(a.name for a in mesh.attributes if a.name.startswith("meshseg")),
        "source_matrix": matrix(source),
        "source_center": area_center(mesh),
        "source_hidden": source.hide_get() or source.hide_render,
    }
    if "meshseg_part" in mesh.attributes:
        out["labels"] = face_ints(mesh, "meshseg_part")
        out["levels"] = {
            a.name: face_ints(mesh, a.name)
            for a in mesh.attributes
            if a.name.startswith("meshseg_level")
        }
        index = np.zeros(len(mesh.polygons), dtype=np.int32)
        mesh.polygons.foreach_get("material_index", index)
        out["material_index"] = index.tolist()
        out["materials"] = [
            {"name": m.name, "color": list(m.diffuse_color), "part": m.get("meshseg_part")}
            for m in mesh.materials
        ]
    out["objects"] = {
        obj.name: {
            "faces": len(obj.data.polygons),
            "parts": sorted(set(face_ints(obj.data, "meshseg_part"))),
            "materials": [m.name for m in obj.data.materials],
            "matrix": matrix(obj),
            "center": area_center(obj.data),
            "collections": [c.name for c in obj.users_collection],
        }
        for obj in bpy.data.objects
        if obj.get("meshseg_source") == source_name
    }
    out["collections"] = {
        c.name: {
            "objects": sorted(o.name for o in c.objects),
            "children": sorted(child.name for child in c.children),
            "parents": sorted(
                p.name
                for p in [bpy.context.scene.collection, *bpy.data.collections]
                if c.name in p.children
            ),
        }
        for c in bpy.data.collections
        if c.get("meshseg_source") == source_name
    }
    return out


def run_case(case: dict) -> dict:
    clear_scene()
    prefs = bpy.context.preferences.addons[ADDON].preferences
    prefs.python = case.get("prefs_python", "")
    prefs.site_packages = ""
    obj = import_mesh(case)
    name = obj.name
    if case.get("active") == "camera":
        bpy.ops.object.camera_add()
    if case.get("undo"):
        bpy.ops.ed.undo_push(message="before meshseg")
    result: dict = {}
    try:
        result["returned"] = sorted(bpy.ops.object.meshseg_segment("EXEC_DEFAULT", **case["props"]))
    except RuntimeError as exc:  # an ERROR report from a script call
        result["error"] = str(exc)
    if case.get("again"):  # the same mesh again with other options (its outcome is reused)
        bpy.context.view_layer.objects.active = bpy.data.objects[name]
        bpy.ops.object.meshseg_segment("EXEC_DEFAULT", **case["again"])
    result.update(describe(name))
    if case.get("undo"):
        # the step Blender makes after an operator with UNDO ends in its interface (a call
        # from a script makes none); Ctrl+Z then goes back to the step before the run
        bpy.ops.ed.undo_push(message="Segment Mesh (meshseg)")
        bpy.ops.ed.undo()
        result["after_undo"] = describe(name)
    return result


def import_gltf(case: dict) -> dict:
    clear_scene()
    bpy.ops.import_scene.gltf(filepath=case["gltf"])
    return {
        "objects": {
            obj.name: {
                "type": obj.type,
                "parent": obj.parent.name if obj.parent else None,
                "faces": len(obj.data.polygons) if obj.type == "MESH" else 0,
            }
            for obj in bpy.data.objects
        }
    }


def main() -> None:
    plan = json.loads(open(sys.argv[1], encoding="utf-8").read())
    out: dict = {}
    installed = bpy.ops.extensions.package_install_files(
        filepath=plan["zip"], repo="user_default", enable_on_install=True
    )
    out["install"] = {
        "returned": sorted(installed),
        "enabled": ADDON in bpy.context.preferences.addons,
        "operator": hasattr(bpy.ops.object, "meshseg_segment"),
        "bl_options": sorted(bpy.ops.object.meshseg_segment.bl_options),
        "menu": any(
            getattr(f, "__module__", "").startswith(ADDON)
            for f in bpy.types.VIEW3D_MT_object._dyn_ui_initialize()
        ),
    }
    for name, case in plan["cases"].items():
        try:
            out[name] = import_gltf(case) if "gltf" in case else run_case(case)
        except Exception:
            out[name] = {"driver_error": traceback.format_exc()}
    sys.stdout.write("RESULT " + json.dumps(out) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
