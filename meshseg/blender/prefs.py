"""The add-on's preferences: where Blender's Python finds meshseg."""

from __future__ import annotations

import bpy
from bpy.props import StringProperty

from . import job as jobs


class MeshsegPreferences(bpy.types.AddonPreferences):
    """Which Python runs meshseg, and a folder to find it in.

    Empty (the default), the add-on runs meshseg with Blender's own Python, which
    finds it when it was installed there (``<blender python> -m pip install <meshseg folder>``).
    """

    bl_idname = __package__

    python: StringProperty(
        name="Python",
        description="A Python that has meshseg installed (a virtual environment's bin/python, "
        "say); empty: Blender's own Python",
        subtype="FILE_PATH",
        default="",
    )
    site_packages: StringProperty(
        name="Site-packages",
        description="A folder holding meshseg and its dependencies for Blender's Python (a "
        "virtual environment's lib/python3.11/site-packages, of the same Python version as "
        "Blender's), put first on its path when it runs meshseg",
        subtype="DIR_PATH",
        default="",
    )

    def draw(self, context):
        layout = self.layout
        layout.label(text="meshseg runs in a Python process of its own. Leave both empty if")
        layout.label(text="meshseg is installed in Blender's Python (python -m pip install ...).")
        layout.prop(self, "python")
        layout.prop(self, "site_packages")
        layout.operator(MESHSEG_OT_check.bl_idname, icon="CHECKMARK")


class MESHSEG_OT_check(bpy.types.Operator):
    """Check that the add-on finds meshseg, and say which one"""

    bl_idname = "preferences.meshseg_check"
    bl_label = "Check meshseg"

    def execute(self, context):
        from .ops import preferences

        python, site = preferences(context)
        found = jobs.find_meshseg(python, site)
        if found.startswith("meshseg: "):
            self.report({"ERROR"}, found)
            return {"CANCELLED"}
        self.report({"INFO"}, found)
        return {"FINISHED"}
