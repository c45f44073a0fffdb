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
import time
import traceback
import types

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


def decorate(obj) -> None:
    """Data the parts must carry: a UV map, a point color, sharp edges, a face attribute."""
    mesh = obj.data
    n_loops = len(mesh.loops)
    uv = mesh.uv_layers.new(name="UVMap")
    uv.data.foreach_set("uv", np.stack([np.arange(n_loops), -np.arange(n_loops)], 1).ravel())
    co = np.zeros(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    color = np.column_stack([co.reshape(-1, 3), np.ones(len(mesh.vertices))])
    mesh.attributes.new("col", "FLOAT_COLOR", "POINT").data.foreach_set("color", color.ravel())
    pairs = np.zeros(len(mesh.edges) * 2, dtype=np.int64)
    mesh.edges.foreach_get("vertices", pairs)
    sharp = pairs.reshape(-1, 2).sum(axis=1) % 3 == 0
    mesh.attributes.new("sharp_edge", "BOOLEAN", "EDGE").data.foreach_set("value", sharp)
    tag = np.arange(len(mesh.polygons), dtype=np.int32)
    mesh.attributes.new("tag", "INT", "FACE").data.foreach_set("value", tag)


def _values(mesh, name: str, key: str, width: int) -> np.ndarray:
    data = mesh.attributes[name].data
    out = np.zeros(len(data) * width)
    data.foreach_get(key, out)
    return out.reshape(-1, width) if width > 1 else out


def _corner_vertices(mesh) -> np.ndarray:
    out = np.zeros(len(mesh.loops), dtype=np.int64)
    mesh.loops.foreach_get("vertex_index", out)
    return out


def _edge_flags(mesh, name: str) -> dict:
    pairs = np.zeros(len(mesh.edges) * 2, dtype=np.int64)
    mesh.edges.foreach_get("vertices", pairs)
    co = np.zeros(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    flags = _values(mesh, name, "value", 1)
    return {
        tuple(sorted((tuple(co[a]), tuple(co[b])))): bool(f)
        for (a, b), f in zip(pairs.reshape(-1, 2), flags, strict=True)
    }


def carried(source_name: str) -> dict:
    """Whether each part carries the source's decorated data on its own faces, in order."""
    source = bpy.data.objects[source_name].data
    labels = np.array(face_ints(source, "meshseg_part"))
    uv, col = _values(source, "UVMap", "vector", 2), _values(source, "col", "color", 4)
    corner_vertex = _corner_vertices(source)
    sizes = np.zeros(len(source.polygons), dtype=np.int64)
    source.polygons.foreach_get("loop_total", sizes)
    corner_label = np.repeat(labels, sizes)
    sharp = _edge_flags(source, "sharp_edge")
    out = {"tag": True, "uv": True, "col": True, "sharp": True, "sharp_edges": 0}
    for obj in bpy.data.objects:
        if obj.get("meshseg_source") != source_name:
            continue
        part, j = obj.data, obj["meshseg_part"]
        corners = np.flatnonzero(corner_label == j)
        out["tag"] &= bool(
            np.array_equal(_values(part, "tag", "value", 1), np.flatnonzero(labels == j))
        )
        out["uv"] &= bool(np.array_equal(_values(part, "UVMap", "vector", 2), uv[corners]))
        part_col = _values(part, "col", "color", 4)[_corner_vertices(part)]
        out["col"] &= bool(np.array_equal(part_col, col[corner_vertex[corners]]))
        flags = _edge_flags(part, "sharp_edge")
        out["sharp"] &= all(sharp[edge] == flag for edge, flag in flags.items())
        out["sharp_edges"] += sum(flags.values())
        out["uv_active"] = part.uv_layers.active.name if part.uv_layers.active else None
    return out


def weights(obj) -> None:
    """A vertex group on every vertex and a shape key: what only Blender's separation keeps."""
    group = obj.vertex_groups.new(name="all")
    group.add(list(range(len(obj.data.vertices))), 0.5, "REPLACE")
    obj.shape_key_add(name="Basis")
    obj.shape_key_add(name="Key 1")


def run_case(case: dict) -> dict:
    clear_scene()
    prefs = bpy.context.preferences.addons[ADDON].preferences
    prefs.python = case.get("prefs_python", "")
    prefs.site_packages = ""
    obj = import_mesh(case)
    name = obj.name
    if case.get("decorate"):
        decorate(obj)
    if case.get("weights"):
        weights(obj)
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
    if case.get("decorate"):
        result["carried"] = carried(name)
    if case.get("weights"):
        result["weights"] = {
            o.name: {
                "shape_keys": len(o.data.shape_keys.key_blocks) if o.data.shape_keys else 0,
                "weighted": all(len(v.groups) == 1 for v in o.data.vertices),
            }
            for o in bpy.data.objects
            if o.get("meshseg_source") == name
        }
    if case.get("undo"):
        # the step Blender makes after an operator with UNDO ends in its interface (a call
        # from a script makes none); Ctrl+Z then goes back to the step before the run
        bpy.ops.ed.undo_push(message="Segment Mesh (meshseg)")
        bpy.ops.ed.undo()
        result["after_undo"] = describe(name)
    return result


class _WindowManager:
    """The window manager's timer, progress and modal-handler calls, recorded."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.progress: list[int] = []

    def event_timer_add(self, step, window=None):
        self.calls.append("timer_add")
        return object()

    def event_timer_remove(self, timer) -> None:
        self.calls.append("timer_remove")

    def modal_handler_add(self, operator) -> None:
        self.calls.append("modal_handler_add")

    def progress_begin(self, low, high) -> None:
        self.calls.append("progress_begin")

    def progress_update(self, value) -> None:
        self.progress.append(int(value))

    def progress_end(self) -> None:
        self.calls.append("progress_end")


class _Context:
    """Blender's context, but its window manager and status bar recorded (no event loop)."""

    def __init__(self) -> None:
        self.window_manager = _WindowManager()
        self.status: list[str | None] = []
        self.workspace = self
        self.window = None

    def status_text_set(self, text) -> None:
        self.status.append(text)

    def __getattr__(self, name):
        return getattr(bpy.context, name)


def modal_case(case: dict) -> dict:
    """The operator's invoke and modal methods, driven by TIMER and ESC events as Blender would.

    The module has no event loop, so the events are made here and the window manager's calls
    recorded; the methods, the worker and the scene are the real ones.
    """
    clear_scene()
    ops = sys.modules[f"{ADDON}.ops"]
    ops._LAST.clear()  # a run of its own, not the outcome of an earlier case
    name = import_mesh(case).name
    operator_class = ops.MESHSEG_OT_segment

    class Operator:
        config, k, separate, explode, show_dialog = "default", 0, False, 0.0, False
        _job = _timer = None

        def __init__(self) -> None:
            self.reports: list[list[str]] = []
            for key, value in case["props"].items():
                setattr(self, key, value)

        def report(self, kind, message) -> None:
            self.reports.append([sorted(kind)[0], message])

    for method in ("invoke", "modal", "cancel", "_end", "_status", "_source", "_prepare"):
        setattr(Operator, method, operator_class.__dict__[method])
    for method in ("_start", "_finish_run"):
        setattr(Operator, method, operator_class.__dict__[method])
    operator, context = Operator(), _Context()
    out: dict = {"invoked": sorted(operator.invoke(context, None))}
    events, returned = 0, ["PASS_THROUGH"]
    deadline = time.monotonic() + 120
    while returned == ["PASS_THROUGH"] and time.monotonic() < deadline:
        if case.get("escape_after") is not None and events >= case["escape_after"]:
            event = types.SimpleNamespace(type="ESC", value="PRESS", timer=None)
        elif case.get("move_vertex") and events == 1:
            bpy.data.objects[name].data.vertices[0].co.x += 1.0  # the mesh changes meanwhile
            event = types.SimpleNamespace(type="TIMER", value="NOTHING", timer=operator._timer)
        else:
            event = types.SimpleNamespace(type="TIMER", value="NOTHING", timer=operator._timer)
        if events == 0:  # an unrelated event first: passed on to Blender, the run goes on
            event = types.SimpleNamespace(type="MOUSEMOVE", value="NOTHING", timer=None)
        returned = sorted(operator.modal(context, event))
        events += 1
        time.sleep(0.05)
    worker = operator._job.process
    out.update(
        returned=returned,
        events=events,
        reports=operator.reports,
        status=context.status,
        progress=context.window_manager.progress,
        calls=context.window_manager.calls,
        worker_ended=worker.poll() is not None,
        temp_left=operator._job.folder.exists(),
    )
    out.update(describe(name))
    return out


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
    # the preferences' Check meshseg button, with the default Python and a wrong one
    out["install"]["check"] = sorted(bpy.ops.preferences.meshseg_check())
    prefs = bpy.context.preferences.addons[ADDON].preferences
    prefs.python = "/nonexistent/python"
    try:
        bpy.ops.preferences.meshseg_check()
    except RuntimeError as exc:
        out["install"]["check_error"] = str(exc)
    prefs.python = ""
    for name, case in plan["cases"].items():
        try:
            if "gltf" in case:
                out[name] = import_gltf(case)
            elif case.get("modal"):
                out[name] = modal_case(case)
            else:
                out[name] = run_case(case)
        except Exception:
            out[name] = {"driver_error": traceback.format_exc()}
    sys.stdout.write("RESULT " + json.dumps(out) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
