"""What a finished run writes into Blender: attributes, materials, part objects, collections.

Everything here runs on Blender's main thread, after the worker has ended.
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix, Vector

from .nesting import Node, part_tree

#: The face attribute holding each face's part (the ``.seg``'s labels).
PART_ATTRIBUTE = "meshseg_part"

#: Face attributes of a hierarchical run's levels: ``meshseg_level1`` ...
LEVEL_ATTRIBUTE = "meshseg_level{}"

#: Custom property naming the source object on everything a run made from it.
SOURCE_KEY = "meshseg_source"


def corner_loops(mesh: bpy.types.Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Each polygon's corner count, and the loop of every corner, polygon after polygon.

    Returns
    -------
    sizes : (f,) int32
        Corners of each polygon.
    loops : (sum(sizes),) int64
        The loop (index into ``mesh.loops``) of every corner, in polygon order.
    """
    sizes = np.empty(len(mesh.polygons), dtype=np.int32)
    starts = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", sizes)
    mesh.polygons.foreach_get("loop_start", starts)
    offsets = np.zeros(len(sizes), dtype=np.int64)
    np.cumsum(sizes[:-1], out=offsets[1:])
    loops = np.arange(int(sizes.sum()), dtype=np.int64)
    if not np.array_equal(offsets, starts):  # polygons whose loops are not in polygon order
        loops += np.repeat(starts - offsets, sizes)
    return sizes, loops


def mesh_arrays(mesh: bpy.types.Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A mesh's vertices and polygons, in Blender's order.

    Returns
    -------
    vertices : (n, 3) float32
        Positions in the object's own (local) coordinates.
    corners : (sum(sizes),) int32
        The vertex of each corner, polygon after polygon, in each polygon's loop order.
    sizes : (f,) int32
        Corners of each polygon.
    """
    vertices = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", vertices)
    sizes, loops = corner_loops(mesh)
    loop_vertex = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", loop_vertex)
    return vertices.reshape(-1, 3), loop_vertex[loops], sizes


def set_face_attribute(mesh: bpy.types.Mesh, name: str, values: np.ndarray) -> None:
    """An INT face attribute ``name`` holding ``values`` (f,), replacing one of that name."""
    old = mesh.attributes.get(name)
    if old is not None:
        mesh.attributes.remove(old)
    attribute = mesh.attributes.new(name, "INT", "FACE")
    attribute.data.foreach_set("value", np.ascontiguousarray(values, dtype=np.int32))


def srgb_to_linear(colors: np.ndarray) -> np.ndarray:
    """(k, 3) uint8 sRGB colors as (k, 3) float linear RGB (what Blender's colors hold)."""
    c = np.asarray(colors, dtype=np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def part_materials(source: bpy.types.Object, colors: np.ndarray) -> list[bpy.types.Material]:
    """One material per part, ``<object>.part <j>`` in meshseg's palette (reused on a re-run)."""
    materials = []
    for j, rgb in enumerate(srgb_to_linear(colors)):
        name = f"{source.name}.part {j}"
        material = bpy.data.materials.get(name) or bpy.data.materials.new(name)
        rgba = (*(float(x) for x in rgb), 1.0)
        material.diffuse_color = rgba  # the viewport's and Workbench's color
        if material.node_tree is None:  # Blender 4.x; materials always have nodes from 5.0
            material.use_nodes = True
        for node in material.node_tree.nodes:
            if node.type == "BSDF_PRINCIPLED":
                node.inputs["Base Color"].default_value = rgba
        material[SOURCE_KEY] = source.name
        material["meshseg_part"] = j
        materials.append(material)
    return materials


def assign_materials(
    mesh: bpy.types.Mesh, materials: list[bpy.types.Material], labels: np.ndarray
) -> None:
    """The mesh's materials become ``materials``, polygon ``i`` taking ``materials[labels[i]]``."""
    mesh.materials.clear()
    for material in materials:
        mesh.materials.append(material)
    mesh.polygons.foreach_set("material_index", np.ascontiguousarray(labels, dtype=np.int32))
    mesh.update()


def remove_previous(source: bpy.types.Object) -> None:
    """Remove the part objects and collections an earlier run made from ``source``."""
    for obj in [o for o in bpy.data.objects if o.get(SOURCE_KEY) == source.name]:
        mesh = obj.data if obj.type == "MESH" else None
        bpy.data.objects.remove(obj)
        if mesh is not None and mesh.users == 0:
            bpy.data.meshes.remove(mesh)
    for collection in [c for c in bpy.data.collections if c.get(SOURCE_KEY) == source.name]:
        bpy.data.collections.remove(collection)


#: How each attribute type is read and written: the foreach key, values per element, dtype.
_ATTRIBUTE_VALUES = {
    "FLOAT": ("value", 1, np.float32),
    "INT": ("value", 1, np.int32),
    "INT8": ("value", 1, np.int32),
    "BOOLEAN": ("value", 1, bool),
    "FLOAT_VECTOR": ("vector", 3, np.float32),
    "FLOAT2": ("vector", 2, np.float32),
    "FLOAT_COLOR": ("color", 4, np.float32),
    "BYTE_COLOR": ("color", 4, np.float32),
    "INT32_2D": ("value", 2, np.int32),
    "INT16_2D": ("value", 2, np.int32),
    "QUATERNION": ("value", 4, np.float32),
}


def separate_parts(
    context, source: bpy.types.Object, labels: np.ndarray, materials: list[bpy.types.Material]
) -> dict[int, bpy.types.Object]:
    """One object per part, ``<source>.part <j>``, with the faces of part ``j`` (the source stays).

    Every part is a copy of the source object (its transform, modifiers,
    constraints and parent) with a mesh of the part's faces, in their order,
    the vertices they use, the source mesh's attributes on them (UV maps,
    colors, sharp edges and seams, creases, ``meshseg_part`` ...) and the
    part's material only. The mesh is built from arrays
    (:func:`_part_from_arrays`): about 17 times faster than Blender's
    Separate by Material on 800k faces in 19 parts (0.8 s against 13.4 s). A
    mesh with shape keys or vertex group weights, which are not attributes,
    is cut by Blender's Separate by Material instead, which keeps them.
    """
    if source.data.shape_keys is not None or len(source.vertex_groups):
        return _separate_with_blender(context, source, len(materials))
    mesh = source.data
    vertices = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", vertices)
    sizes, loops = corner_loops(mesh)
    loop_vertex = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", loop_vertex)
    attributes = []
    for attribute in mesh.attributes:
        how = _ATTRIBUTE_VALUES.get(attribute.data_type)
        required = getattr(attribute, "is_required", attribute.name == "position")
        if attribute.is_internal or required or how is None:
            continue
        if attribute.name == "material_index" or attribute.domain not in _DOMAINS:
            continue
        key, width, dtype = how
        values = np.empty(len(attribute.data) * width, dtype=dtype)
        attribute.data.foreach_get(key, values)
        shape = (-1, width) if width > 1 else (-1,)
        attributes.append(
            (attribute.name, attribute.domain, attribute.data_type, key, values.reshape(shape))
        )
    edges = None
    if any(domain == "EDGE" for _, domain, *_ in attributes):
        pairs = np.empty(len(mesh.edges) * 2, dtype=np.int64)
        mesh.edges.foreach_get("vertices", pairs)
        edges = _edge_index(pairs.reshape(-1, 2), len(mesh.vertices))
    labels = np.asarray(labels)
    corner_face = np.repeat(labels, sizes)
    uv_active = mesh.uv_layers.active.name if mesh.uv_layers.active else None
    uv_render = next((uv.name for uv in mesh.uv_layers if uv.active_render), None)
    parts: dict[int, bpy.types.Object] = {}
    for j, material in enumerate(materials):
        name = f"{source.name}.part {j}"
        faces = np.flatnonzero(labels == j)
        corners = np.flatnonzero(corner_face == j)
        part = _part_from_arrays(
            name, vertices.reshape(-1, 3), loop_vertex[loops[corners]], sizes[faces]
        )
        used = np.unique(loop_vertex[loops[corners]])
        index = {"POINT": used, "FACE": faces, "CORNER": loops[corners]}
        if edges is not None:
            part_pairs = np.empty(len(part.edges) * 2, dtype=np.int64)
            part.edges.foreach_get("vertices", part_pairs)
            index["EDGE"] = edges(used[part_pairs.reshape(-1, 2)])
        for attr_name, domain, data_type, key, values in attributes:
            target = part.attributes.get(attr_name) or part.attributes.new(
                attr_name, data_type, domain
            )
            if target.domain == domain and target.data_type == data_type:
                target.data.foreach_set(key, np.ascontiguousarray(values[index[domain]]).ravel())
        if uv_active is not None and uv_active in part.uv_layers:
            part.uv_layers.active = part.uv_layers[uv_active]
        if uv_render is not None and uv_render in part.uv_layers:
            part.uv_layers[uv_render].active_render = True
        part.materials.append(material)
        obj = source.copy()
        obj.data = part
        obj.name = name
        for collection in source.users_collection or [context.scene.collection]:
            collection.objects.link(obj)
        obj[SOURCE_KEY] = source.name
        obj["meshseg_part"] = j
        parts[j] = obj
    return parts


_DOMAINS = ("POINT", "EDGE", "FACE", "CORNER")


def _part_from_arrays(
    name: str, vertices: np.ndarray, corners: np.ndarray, sizes: np.ndarray
) -> bpy.types.Mesh:
    """A mesh of the polygons ``corners``/``sizes``, on the vertices they use (renumbered)."""
    used, renumbered = np.unique(corners, return_inverse=True)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(used))
    mesh.vertices.foreach_set("co", np.ascontiguousarray(vertices[used]).ravel())
    mesh.loops.add(len(corners))
    mesh.loops.foreach_set("vertex_index", renumbered.astype(np.int32))
    starts = np.zeros(len(sizes), dtype=np.int32)
    np.cumsum(sizes[:-1], out=starts[1:])
    mesh.polygons.add(len(sizes))
    mesh.polygons.foreach_set("loop_start", starts)
    mesh.update(calc_edges=True)
    return mesh


def _edge_index(pairs: np.ndarray, n_vertices: int):
    """A function from (m, 2) vertex pairs to the index of their edge among ``pairs``."""
    keys = np.sort(pairs, axis=1) @ np.array([n_vertices, 1], dtype=np.int64)
    order = np.argsort(keys, kind="stable")
    ordered = keys[order]

    def find(wanted: np.ndarray) -> np.ndarray:
        wanted = np.sort(wanted, axis=1) @ np.array([n_vertices, 1], dtype=np.int64)
        return order[np.searchsorted(ordered, wanted)]

    return find


def _separate_with_blender(
    context, source: bpy.types.Object, k: int
) -> dict[int, bpy.types.Object]:
    """The parts cut by Blender's Separate by Material from a copy of ``source``.

    Slower than building them from arrays, but it carries everything a mesh
    holds (shape keys, vertex group weights).
    """
    view_layer = context.view_layer
    copy = source.copy()
    copy.data = source.data.copy()
    for collection in source.users_collection:
        collection.objects.link(copy)
    if not copy.users_collection:
        context.scene.collection.objects.link(copy)
    for obj in list(context.selected_objects):
        obj.select_set(False)
    copy.hide_set(False)
    copy.select_set(True)
    view_layer.objects.active = copy
    with context.temp_override(
        active_object=copy, object=copy, selected_objects=[copy], selected_editable_objects=[copy]
    ):
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        if k > 1:
            bpy.ops.mesh.separate(type="MATERIAL")
        bpy.ops.object.mode_set(mode="OBJECT")
    pieces = [copy] + [o for o in context.selected_objects if o is not copy]
    parts: dict[int, bpy.types.Object] = {}
    for obj in pieces:
        used = {
            obj.material_slots[p.material_index].material
            for p in obj.data.polygons[:1]
            if p.material_index < len(obj.material_slots)
        }
        material = next(iter(used), None)
        if material is None or "meshseg_part" not in material:
            continue
        j = int(material["meshseg_part"])
        obj.data.materials.clear()
        obj.data.materials.append(material)
        obj.data.polygons.foreach_set("material_index", np.zeros(len(obj.data.polygons), np.int32))
        obj.name = obj.data.name = f"{source.name}.part {j}"
        obj[SOURCE_KEY] = source.name
        obj["meshseg_part"] = j
        parts[j] = obj
    return parts


def face_center(mesh: bpy.types.Mesh) -> Vector:
    """The area-weighted mean of a mesh's polygon centers, in its own coordinates."""
    n = len(mesh.polygons)
    area = np.empty(n, dtype=np.float64)
    center = np.empty(n * 3, dtype=np.float64)
    mesh.polygons.foreach_get("area", area)
    mesh.polygons.foreach_get("center", center)
    center = center.reshape(-1, 3)
    total = area.sum()
    mean = (center * area[:, None]).sum(axis=0) / total if total > 0 else center.mean(axis=0)
    return Vector(mean.tolist())


def explode(source: bpy.types.Object, parts: dict[int, bpy.types.Object], factor: float) -> None:
    """Move each part away from the source's center by ``factor`` times its own center's offset.

    The centers are area-weighted means of the faces (:func:`face_center`), so
    a part moves along the line from the object's center through its own,
    ``factor`` times as far as its center lies from the object's (0: in place).
    """
    center = face_center(source.data)
    linear = source.matrix_world.to_3x3()
    for obj in parts.values():
        offset = linear @ ((face_center(obj.data) - center) * factor)
        obj.matrix_world = Matrix.Translation(offset) @ source.matrix_world


def collect(
    context,
    source: bpy.types.Object,
    parts: dict[int, bpy.types.Object],
    tree: Node,
) -> bpy.types.Collection:
    """The parts in collection ``<source> parts``, the tree's nodes as nested collections."""
    parent = source.users_collection[0] if source.users_collection else context.scene.collection
    root = bpy.data.collections.new(f"{source.name} parts")
    root[SOURCE_KEY] = source.name
    parent.children.link(root)

    def fill(collection: bpy.types.Collection, node: Node) -> None:
        for leaf in node.leaves:
            obj = parts[leaf]
            for old in list(obj.users_collection):
                old.objects.unlink(obj)
            collection.objects.link(obj)
        for child in node.nodes:
            sub = bpy.data.collections.new(f"{source.name}.level{child.level} part {child.label}")
            sub[SOURCE_KEY] = source.name
            sub["meshseg_level"] = child.level
            collection.children.link(sub)
            fill(sub, child)

    fill(root, tree)
    return root


def _hide(obj: bpy.types.Object, hidden: bool) -> None:
    """Hide or show ``obj`` in the view layer (nothing when it is not in the view layer)."""
    try:
        obj.hide_set(hidden)
    except RuntimeError:
        pass


def apply_outcome(
    context,
    source: bpy.types.Object,
    labels: np.ndarray,
    levels: np.ndarray,
    colors: np.ndarray,
    separate: bool = False,
    factor: float = 0.0,
) -> dict[int, bpy.types.Object]:
    """Write a run into the scene; returns the part objects (empty without ``separate``).

    The source mesh gets the ``meshseg_part`` face attribute (and
    ``meshseg_level<d>`` for each level of a hierarchical run) and one
    material per part. With ``separate``, the parts become objects (moved
    apart by ``factor``, see :func:`explode`) in a collection of their own,
    nested as the run's tree; the source is then hidden.
    """
    mesh = source.data
    for attribute in [a.name for a in mesh.attributes if a.name.startswith("meshseg_level")]:
        mesh.attributes.remove(mesh.attributes[attribute])
    set_face_attribute(mesh, PART_ATTRIBUTE, labels)
    for d, row in enumerate(levels, start=1):
        set_face_attribute(mesh, LEVEL_ATTRIBUTE.format(d), row)
    materials = part_materials(source, colors)
    assign_materials(mesh, materials, labels)
    remove_previous(source)
    source.hide_render = False
    _hide(source, False)
    if not separate:
        return {}
    parts = separate_parts(context, source, labels, materials)
    if factor:
        explode(source, parts, factor)
    collect(context, source, parts, part_tree(labels, levels))
    _hide(source, True)
    source.hide_render = True
    for obj in parts.values():
        obj.select_set(True)
    if parts:
        context.view_layer.objects.active = parts[min(parts)]
    return parts
