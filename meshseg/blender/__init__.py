"""meshseg's Blender add-on: Object > Segment Mesh (meshseg), operator ``object.meshseg_segment``.

Installed in Blender 4.2 or later as an extension (the zip that
``meshseg blender-addon -o meshseg_blender.zip`` builds). The add-on itself
needs only Blender; it runs meshseg in a Python process of its own (see
:mod:`.job` and the add-on's preferences), so meshseg and its dependencies
need not match the modules loaded in Blender. Nothing here imports ``bpy``
until Blender calls :func:`register`, so ``meshseg.blender`` imports anywhere.
"""

from __future__ import annotations

_classes: list = []


def register() -> None:
    """Register the operator, the preferences and the Object menu entry (Blender calls it)."""
    import bpy

    from .ops import MESHSEG_OT_segment, menu_entry
    from .prefs import MESHSEG_OT_check, MeshsegPreferences

    _classes[:] = [MeshsegPreferences, MESHSEG_OT_check, MESHSEG_OT_segment]
    for cls in _classes:
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_object.append(menu_entry)


def unregister() -> None:
    """Undo :func:`register` (Blender calls it when the add-on is disabled)."""
    import bpy

    from .ops import menu_entry

    bpy.types.VIEW3D_MT_object.remove(menu_entry)
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)
    _classes.clear()
