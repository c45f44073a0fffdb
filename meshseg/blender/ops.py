"""The operator ``object.meshseg_segment`` (Object > Segment Mesh (meshseg))."""

from __future__ import annotations

import hashlib
import os

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from . import job as jobs
from .scene import apply_outcome, mesh_arrays

#: The shipped configs' names, asked of the worker's meshseg once (for the config field's list).
_CONFIGS: list[str] = []

#: The last run's outcome by (mesh, config, k): "Adjust Last Operation" changing only
#: "separate parts" or the exploded view reuses it instead of segmenting again.
_LAST: dict[tuple, jobs.Outcome] = {}


def preferences(context) -> tuple[str, str]:
    """The add-on's (python, site_packages) preferences ("" when unset)."""
    addon = context.preferences.addons.get(__package__)
    prefs = getattr(addon, "preferences", None)
    python = bpy.path.abspath(getattr(prefs, "python", "") or "")
    site = bpy.path.abspath(getattr(prefs, "site_packages", "") or "")
    return python, site


def _config_names(self, context, edit_text):
    if not _CONFIGS:
        _CONFIGS.extend(jobs.list_configs(*preferences(context)) or ["default"])
    return [name for name in _CONFIGS if edit_text.lower() in name.lower()]


def config_argument(config: str) -> str:
    """A shipped config's name as it is; a file path made absolute (``//``: the .blend's folder)."""
    config = config.strip() or "default"
    looks_like_path = (
        config.startswith("//")
        or os.sep in config
        or "/" in config
        or config.lower().endswith((".yaml", ".yml"))
    )
    if not looks_like_path:
        return config
    path = os.path.abspath(bpy.path.abspath(config))
    if not os.path.isfile(path):
        raise jobs.JobError(
            f"meshseg: config file {path!r} not found; give a shipped config's name "
            "(default, hierarchical, ...) or an existing YAML file"
        )
    return path


def _mesh_key(arrays: tuple[np.ndarray, ...], config: str, k: int) -> tuple:
    digest = hashlib.sha256()
    for array in arrays:
        digest.update(np.ascontiguousarray(array).tobytes())
        digest.update(b"|")
    return (digest.hexdigest(), config, int(k))


class MESHSEG_OT_segment(bpy.types.Operator):
    """Segment the active mesh into parts with meshseg (spectral segmentation)"""

    bl_idname = "object.meshseg_segment"
    bl_label = "Segment Mesh (meshseg)"
    bl_options = {"REGISTER", "UNDO"}

    config: StringProperty(
        name="Config",
        description="A config shipped with meshseg (default, hierarchical, fixed-k, ...) or the "
        "path of a YAML config file",
        default="default",
        search=_config_names,
        search_options={"SORT", "SUGGESTION"},
    )
    k: IntProperty(
        name="Parts",
        description="Number of parts; 0 lets the config choose it (automatic in the default)",
        default=0,
        min=0,
        soft_max=40,
    )
    separate: BoolProperty(
        name="Separate Parts",
        description="Make one object per part (named after the object) in a collection of "
        "their own, nested as the tree of a hierarchical config; the object itself is hidden",
        default=False,
    )
    explode: FloatProperty(
        name="Exploded View",
        description="Move each separated part away from the object's center by this factor of "
        "its own center's distance from it (0: in place)",
        default=0.0,
        min=0.0,
        soft_max=2.0,
    )
    show_dialog: BoolProperty(options={"HIDDEN", "SKIP_SAVE"}, default=False)

    _job: jobs.Job | None = None
    _timer = None

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "config")
        layout.prop(self, "k")
        layout.prop(self, "separate")
        row = layout.row()
        row.enabled = self.separate
        row.prop(self, "explode")

    # -- the checks and the run's start, shared by execute and invoke ---------------------

    def _source(self, context) -> bpy.types.Object:
        obj = context.active_object
        if obj is None:
            raise jobs.JobError("meshseg: no active object; select a mesh object")
        if obj.type != "MESH":
            raise jobs.JobError(
                f"meshseg: {obj.name!r} is a {obj.type.lower()}, not a mesh; select a mesh object"
            )
        if obj.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        if len(obj.data.polygons) == 0:
            raise jobs.JobError(f"meshseg: {obj.name!r} has no faces; give a mesh with faces")
        return obj

    def _prepare(self, context):
        source = self._source(context)
        arrays = mesh_arrays(source.data)
        config = config_argument(self.config)
        self._source_name = source.name
        self._key = _mesh_key(arrays, config, self.k)
        return source, arrays, config

    def _start(self, context, arrays, config) -> jobs.Job:
        python, site = preferences(context)
        return jobs.Job(*arrays, config=config, k=self.k, python=python, site_packages=site)

    def _finish_run(self, context, outcome: jobs.Outcome) -> set[str]:
        source = bpy.data.objects.get(self._source_name)
        if source is None or source.type != "MESH":
            raise jobs.JobError(f"meshseg: {self._source_name!r} is gone; nothing was changed")
        if source.mode != "OBJECT":
            with context.temp_override(active_object=source, object=source):
                bpy.ops.object.mode_set(mode="OBJECT")
        arrays = mesh_arrays(source.data)
        if _mesh_key(arrays, self._key[1], self._key[2]) != self._key:
            raise jobs.JobError(
                f"meshseg: {source.name!r} changed while meshseg ran; nothing was changed, run it "
                "again"
            )
        _LAST.clear()
        _LAST[self._key] = outcome
        parts = apply_outcome(
            context,
            source,
            outcome.labels,
            outcome.levels,
            outcome.colors,
            separate=self.separate,
            factor=self.explode,
        )
        what = f", {len(parts)} objects" if parts else ""
        self.report(
            {"INFO"},
            f"meshseg: {source.name}: {len(outcome.colors)} parts{what} "
            f"({outcome.report.get('seconds', 0):.1f} s)",
        )
        return {"FINISHED"}

    # -- from a script, and "Adjust Last Operation": the run ends before execute returns ----

    def execute(self, context):
        if self.show_dialog:  # OK in the dialog: the run goes on in the background
            self.show_dialog = False
            bpy.ops.object.meshseg_segment(
                "INVOKE_DEFAULT",
                config=self.config,
                k=self.k,
                separate=self.separate,
                explode=self.explode,
            )
            return {"CANCELLED"}  # the modal run makes the undo step, not this one
        try:
            _, arrays, config = self._prepare(context)
            outcome = _LAST.get(self._key)
            if outcome is None:
                outcome = self._start(context, arrays, config).wait()
            return self._finish_run(context, outcome)
        except jobs.JobError as exc:
            self.report({"ERROR"}, str(exc))
        except Exception as exc:  # never a traceback in Blender: one line, the error's kind
            self.report({"ERROR"}, jobs.one_line(f"meshseg: {type(exc).__name__}: {exc}"))
        return {"CANCELLED"}

    # -- from the menu: a dialog, then a modal run that leaves Blender responsive -----------

    def invoke(self, context, event):
        if self.show_dialog:
            return context.window_manager.invoke_props_dialog(self, width=360)
        try:
            _, arrays, config = self._prepare(context)
            outcome = _LAST.get(self._key)
            if outcome is not None:
                return self._finish_run(context, outcome)
            self._job = self._start(context, arrays, config)
        except jobs.JobError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        except Exception as exc:
            self.report({"ERROR"}, jobs.one_line(f"meshseg: {type(exc).__name__}: {exc}"))
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        self._status(context, self._job.progress.text())
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC" and event.value == "PRESS":
            self._job.cancel()
            self._end(context)
            self.report({"WARNING"}, "meshseg: stopped; the mesh is unchanged")
            return {"CANCELLED"}
        if event.type != "TIMER" or event.timer is not self._timer:
            return {"PASS_THROUGH"}
        ended = self._job.poll()
        progress = self._job.progress
        context.window_manager.progress_update(int(100 * progress.fraction()))
        self._status(context, progress.text())
        if not ended:
            return {"PASS_THROUGH"}
        self._end(context)
        try:
            if self._job.error is not None:
                raise jobs.JobError(self._job.error)
            return self._finish_run(context, self._job.outcome)
        except jobs.JobError as exc:
            self.report({"ERROR"}, str(exc))
        except Exception as exc:
            self.report({"ERROR"}, jobs.one_line(f"meshseg: {type(exc).__name__}: {exc}"))
        return {"CANCELLED"}

    def cancel(self, context):
        """Blender ends the operator (the file is closed, say): stop the run."""
        if self._job is not None:
            self._job.cancel()
        self._end(context)

    def _end(self, context) -> None:
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        self._status(context, None)

    @staticmethod
    def _status(context, text: str | None) -> None:
        workspace = getattr(context, "workspace", None)
        if workspace is not None:
            workspace.status_text_set(text)


def menu_entry(self, context):
    """Object > Segment Mesh (meshseg): the operator with its dialog."""
    self.layout.separator()
    entry = self.layout.operator(MESHSEG_OT_segment.bl_idname, icon="MOD_EXPLODE")
    entry.show_dialog = True
