"""Render docs/blender-cow.png: the cow's parts in an exploded view, drawn by Blender itself.

Run with the Python that has bpy (Blender as a module, the ``blender`` extra) and
the shared data::

    MESHSEG_DATA=$MESHSEG_DATA .venv/bin/python docs/blender_render.py

It builds the add-on's zip, installs and enables it as an extension in a
temporary Blender user folder, imports the cow with Blender's OBJ importer, runs
``object.meshseg_segment`` (default config, separate parts, exploded view 0.6)
and renders the parts with the Workbench engine, headless, each in its part's
material color. Workbench renders here without a GPU (Mesa's software OpenGL
through EGL); the image is written atomically.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUTPUT = ROOT / "docs" / "blender-cow.png"
ADDON = "bl_ext.user_default.meshseg"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mesh", help="default: $MESHSEG_DATA/meshes/cow.obj")
    parser.add_argument("--explode", type=float, default=0.6)
    parser.add_argument("--size", type=int, nargs=2, default=(1000, 600), metavar=("W", "H"))
    parser.add_argument("-o", "--output", default=str(OUTPUT))
    args = parser.parse_args()
    data = os.environ.get("MESHSEG_DATA")
    mesh = Path(args.mesh) if args.mesh else Path(data or ".") / "meshes" / "cow.obj"
    if not mesh.is_file():
        sys.exit(f"blender_render: {mesh} not found; set MESHSEG_DATA or give --mesh")
    with tempfile.TemporaryDirectory(prefix="meshseg-render-") as folder:
        os.environ["BLENDER_USER_RESOURCES"] = str(Path(folder) / "user")  # before bpy loads
        render(mesh, args.explode, tuple(args.size), Path(args.output), Path(folder))
    return 0


def render(mesh: Path, factor: float, size: tuple[int, int], output: Path, folder: Path) -> None:
    import bpy
    from mathutils import Vector

    from meshseg.blender.build import write_addon_zip

    zip_path = write_addon_zip(folder / "meshseg_blender.zip")
    bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo="user_default", enable_on_install=True
    )
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    bpy.ops.wm.obj_import(filepath=str(mesh))  # Y up in the file, Z up in Blender
    source = bpy.context.active_object
    bpy.ops.object.meshseg_segment("EXEC_DEFAULT", separate=True, explode=factor)
    parts = [o for o in bpy.data.objects if o.get("meshseg_source") == source.name]

    scene = bpy.context.scene
    scene.render.engine = "BLENDER_WORKBENCH"
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "MATERIAL"  # each part's material color (meshseg's palette)
    shading.show_cavity = True
    shading.cavity_type = "WORLD"
    shading.show_object_outline = True
    shading.object_outline_color = (0.15, 0.15, 0.15)
    scene.display.render_aa = "16"
    scene.view_settings.view_transform = "Standard"
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.world = scene.world or bpy.data.worlds.new("World")
    scene.world.color = (0.93, 0.93, 0.93)
    shading.background_type = "WORLD"

    # a camera that frames every part, from the front-left and a little above
    corners = [o.matrix_world @ Vector(c) for o in parts for c in o.bound_box]
    low = Vector([min(c[i] for c in corners) for i in range(3)])
    high = Vector([max(c[i] for c in corners) for i in range(3)])
    center = (low + high) / 2
    radius = max((c - center).length for c in corners)
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(camera)
    camera.data.lens = 50
    fov = min(camera.data.angle_x, camera.data.angle_y)
    direction = Vector((0.75, -1.0, 0.45)).normalized()
    camera.location = center + direction * (radius / math.sin(fov / 2) * 0.8)
    camera.rotation_euler = (-direction).to_track_quat("-Z", "Y").to_euler()
    scene.camera = camera

    temp = output.with_name(output.stem + ".tmp.png")
    scene.render.filepath = str(temp)
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.image_settings.compression = 100
    bpy.ops.render.render(write_still=True)
    temp.replace(output)
    print(f"wrote {output} ({len(parts)} parts, exploded x{factor}, {size[0]}x{size[1]})")


if __name__ == "__main__":
    raise SystemExit(main())
