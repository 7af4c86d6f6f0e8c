# SPDX-License-Identifier: MIT OR Apache-2.0
"""tssr remesh: generate an artist-style low-poly triangle mesh for the selected objects.

Object > Remesh with tssr, or the sidebar's tssr tab (View3D > Sidebar). The result is a new object
beside each source (same parent, same world transform); the source is left as it was. The model sees
the evaluated mesh (modifiers applied) in the orientation the viewport shows (z up), and its answer is
mapped back under the source's transform.
"""

import os
import time
import traceback
from array import array

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from . import backend

bl_info = {
    "name": "tssr remesh",
    "author": "tssr contributors",
    "version": (0, 1, 0),
    "blender": (3, 0, 0),
    "location": "View3D > Object > Remesh with tssr; View3D > Sidebar > tssr",
    "description": "Low-poly retopology with tssr (a discrete diffusion mesh generator)",
    "category": "Mesh",
}

# Where make_zip.py --binary puts a tssr binary (the built-in model is embedded in it).
BUNDLED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bin")

# Object types whose evaluated geometry is a mesh (to_mesh works for all of them).
MESH_TYPES = {"MESH", "CURVE", "SURFACE", "META", "FONT"}

BACKENDS = [
    ("AUTO", "Automatic", "The tssr Python package when Blender's Python imports it, else the binary"),
    ("PACKAGE", "Python package", "Only the tssr Python package (import tssr)"),
    ("BINARY", "Binary", "Only the tssr binary (the path below)"),
]


def _prefs(context):
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon else None


class TSSR_AddonPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    binary: StringProperty(
        name="tssr binary",
        description="Path of the tssr executable, or a name looked up on PATH; the default, tssr, is "
        "the binary bundled in the add-on when it has one, else tssr on PATH",
        default="tssr",
        subtype="FILE_PATH",
    )
    backend: EnumProperty(name="Run with", items=BACKENDS, default="AUTO")
    threads: IntProperty(
        name="Threads",
        description="CPU threads for the binary (0: every core)",
        default=0,
        min=0,
    )

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "backend")
        layout.prop(self, "binary")
        layout.prop(self, "threads")
        pkg = backend.import_package()
        layout.label(
            text="Python package: %s" % ("importable" if pkg else "not importable"),
            icon="CHECKMARK" if pkg else "INFO",
        )
        try:
            exe, icon = backend.find_binary(bpy.path.abspath(self.binary), BUNDLED), "CHECKMARK"
        except backend.TssrError as e:
            exe, icon = str(e), "ERROR"
        layout.label(text="Binary: %s" % exe, icon=icon)


FACE_MODES = [
    ("COUNT", "Count", "Generate this many faces"),
    ("RATIO", "Ratio", "Generate this fraction of the evaluated input's triangle count"),
]


def _settings_props(options=frozenset()):
    """The settings, shared by the operator and the scene (what the sidebar panel edits)."""
    props = {
        "face_mode": EnumProperty(options=set(options), name="Faces", items=FACE_MODES, default="COUNT"),
        "faces": IntProperty(
            options=set(options),
            name="Face count",
            description="Triangles to generate (welding can merge a few away; at most the model's limit)",
            default=100,
            min=1,
            soft_max=2000,
        ),
        "ratio": FloatProperty(
            options=set(options),
            name="Ratio",
            description="Faces to generate as a fraction of the evaluated input's triangles",
            default=0.1,
            min=0.0001,
            max=1.0,
            subtype="FACTOR",
        ),
        "seed": IntProperty(
            options=set(options),
            name="Seed",
            description="Seed of the sampler and the point sampling",
            default=0,
            min=0,
        ),
        "steps": IntProperty(
            options=set(options),
            name="Steps",
            description="Denoising steps (0: tssr's default, 3)",
            default=0,
            min=0,
            soft_max=200,
        ),
        "fit": FloatProperty(
            options=set(options),
            name="Fit (bins)",
            description="After decoding, move each vertex by up to this many grid bins to fit the "
            "source's surface, never flipping a face (0: keep the model's grid)",
            default=3.0,
            min=0.0,
            max=4.0,
        ),
        "orient": BoolProperty(
            options=set(options),
            name="Orient",
            description="After decoding, wind the faces consistently and facing the source's surface "
            "normals (moves no vertex; off: each face as the model decoded it)",
            default=True,
        ),
        "candidates": IntProperty(
            options=set(options),
            name="Candidates",
            description="Generate this many meshes and keep the one closest to the source's surface "
            "(each costs a run; 0: tssr's default, 3)",
            default=0,
            min=0,
            max=64,
            soft_max=8,
        ),
        "checkpoint": StringProperty(
            options=set(options),
            name="Checkpoint",
            description="A tssr checkpoint or the authors' released folder (empty: the built-in model)",
            default="",
            subtype="FILE_PATH",
        ),
    }
    return props


SETTINGS = tuple(_settings_props())


class TSSR_Settings(bpy.types.PropertyGroup):
    __annotations__ = _settings_props()


def _evaluated_triangles(context, obj):
    """The evaluated mesh's vertices (linear part of matrix_world applied) and triangles.

    The model is given the shape as the viewport shows it (rotation and scale applied, z up), so
    an object rotated upright is generated upright; the answer is mapped back by the inverse, under
    the unchanged matrix_world. A singular matrix (a zero scale) falls back to object space.
    """
    linear = obj.matrix_world.to_3x3()
    if abs(linear.determinant()) < 1e-12:
        linear = None
    depsgraph = context.evaluated_depsgraph_get()
    ob_eval = obj.evaluated_get(depsgraph)
    mesh = ob_eval.to_mesh()
    try:
        if mesh is None:
            raise backend.TssrError("%s: has no geometry" % obj.name)
        if linear is not None:
            mesh.transform(linear.to_4x4())  # a temporary copy: the object's data is untouched
        mesh.calc_loop_triangles()
        n_v, n_t = len(mesh.vertices), len(mesh.loop_triangles)
        if n_t == 0:
            raise backend.TssrError("%s: the evaluated mesh has no faces" % obj.name)
        coords = array("f", bytes(4 * 3 * n_v))
        mesh.vertices.foreach_get("co", coords)
        tris = array("i", bytes(4 * 3 * n_t))
        mesh.loop_triangles.foreach_get("vertices", tris)
    finally:
        ob_eval.to_mesh_clear()
    return coords, tris, linear


def _new_object(context, src, vertices, faces, linear, matrix, meta):
    """The result as a new object beside ``src``: same collections and parent, and ``matrix``
    (the source's matrix_world when its mesh was taken) as its world matrix."""
    name = "%s_tssr" % src.name
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(vertices, [], faces)
    if linear is not None:
        mesh.transform(linear.inverted().to_4x4())  # back under the source's matrix_world
    mesh.validate(clean_customdata=False)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    collections = [c for c in src.users_collection if c.library is None] or [context.scene.collection]
    for c in collections:
        c.objects.link(obj)
    if src.parent is not None:
        obj.parent = src.parent
        obj.parent_type = src.parent_type
        if src.parent_type == "BONE":
            obj.parent_bone = src.parent_bone
        obj.matrix_parent_inverse = src.matrix_parent_inverse.copy()
        obj.matrix_basis = src.matrix_basis.copy()
    obj.matrix_world = matrix
    meta = dict(meta, faces=len(mesh.polygons))
    obj["tssr"] = meta
    return obj


class OBJECT_OT_tssr_remesh(bpy.types.Operator):
    """Generate a low-poly triangle mesh for each selected object with tssr, as a new object beside it"""

    bl_idname = "object.tssr_remesh"
    bl_label = "Remesh with tssr"
    bl_options = {"REGISTER", "UNDO"}

    # Not remembered between calls: a property the caller did not set comes from the scene's settings
    # (what the sidebar panel shows), so the menu, the panel and a script that sets only some
    # properties all run with them.
    __annotations__ = _settings_props({"SKIP_SAVE"})

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode")
            return False
        return True

    def draw(self, context):
        _draw_settings(self.layout, self)

    # -- shared by execute (blocking) and the modal run ---------------------------------------

    def _fill_from_scene(self, context):
        s = getattr(context.scene, "tssr_settings", None)
        if s is None:
            return
        for key in SETTINGS:
            if not self.properties.is_property_set(key):
                setattr(self, key, getattr(s, key))

    def _prepare(self, context):
        """The objects to remesh and the checks that do not need the model."""
        names = [o.name for o in context.selected_objects if o.type in MESH_TYPES]
        if not names:
            raise backend.TssrError("Remesh with tssr: select at least one mesh object")
        prefs = _prefs(context)
        self._backend = prefs.backend if prefs else "AUTO"
        self._binary = prefs.binary if prefs else "tssr"
        self._threads = prefs.threads if prefs else 0
        self._checkpoint = ""
        if self.checkpoint.strip():
            path = os.path.abspath(bpy.path.abspath(self.checkpoint.strip()))
            if not os.path.exists(path):
                raise backend.TssrError("checkpoint not found: %s" % path)
            self._checkpoint = path
        if self._backend == "BINARY" or (self._backend == "AUTO" and backend.import_package() is None):
            self._binary = backend.find_binary(bpy.path.abspath(self._binary), BUNDLED)
        return names

    def _start(self, context, name):
        src = bpy.data.objects.get(name)
        if src is None:
            raise backend.TssrError("%s: the object is gone" % name)
        coords, tris, linear = _evaluated_triangles(context, src)
        n_tris = len(tris) // 3
        faces = self.faces if self.face_mode == "COUNT" else max(1, round(self.ratio * n_tris))
        job = backend.start(
            self._backend,
            self._binary,
            coords,
            tris,
            faces,
            seed=self.seed,
            steps=self.steps,
            fit=self.fit,
            orient=self.orient,
            candidates=self.candidates,
            checkpoint=self._checkpoint,
            threads=self._threads,
            bundled_dir=BUNDLED,
        )
        job.name, job.linear, job.matrix = name, linear, src.matrix_world.copy()
        job.asked, job.source_triangles = faces, n_tris
        return job

    def _collect(self, context, job):
        """Turn a finished job into an object, or an error report."""
        vertices, faces = job.result()
        if not faces:
            raise backend.TssrError("%s: tssr returned no faces" % job.name)
        src = bpy.data.objects.get(job.name)
        if src is None:
            raise backend.TssrError("%s: the object was removed while tssr ran" % job.name)
        meta = {
            "source": src.name,
            "backend": job.backend,
            "program": job.program,
            "faces_asked": job.asked,
            "source_triangles": job.source_triangles,
            "seed": self.seed,
            "steps": self.steps,
            "fit": self.fit,
            "orient": self.orient,
            "candidates": self.candidates,
            "checkpoint": self._checkpoint,
        }
        obj = _new_object(context, src, vertices, faces, job.linear, job.matrix, meta)
        seconds = time.monotonic() - job.started
        self.report(
            {"INFO"},
            "%s → %s: %d faces (%d asked), %.1f s"
            % (src.name, obj.name, len(obj.data.polygons), job.asked, seconds),
        )
        self._made.append(obj.name)
        return obj

    def _finish(self, context):
        if not self._made:
            return {"CANCELLED"}
        for o in context.selected_objects:
            o.select_set(False)
        for name in self._made:
            obj = bpy.data.objects.get(name)
            if obj is not None and obj.name in context.view_layer.objects:
                obj.select_set(True)
                context.view_layer.objects.active = obj
        return {"FINISHED"}

    def _error(self, name, e):
        if isinstance(e, backend.TssrError):
            msg = str(e)
        else:  # a bug: the message as a report, the traceback in the console as well
            traceback.print_exc()
            msg = "%s: %s (a bug in the tssr add-on; the console has the traceback)" % (type(e).__name__, e)
        if name and not msg.startswith(name):
            msg = "%s: %s" % (name, msg)
        self.report({"ERROR"}, msg)

    # -- blocking: scripts, background mode, redo ----------------------------------------------

    def execute(self, context):
        self._fill_from_scene(context)
        self._made = []
        try:
            names = self._prepare(context)
        except Exception as e:
            self._error("", e)
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, len(names))
        try:
            for k, name in enumerate(names):
                try:
                    job = self._start(context, name)
                    job.wait(lambda j, k=k: wm.progress_update(k + j.fraction()))
                    self._collect(context, job)
                except Exception as e:
                    self._error(name, e)
        finally:
            wm.progress_end()
        return self._finish(context)

    # -- interactive: a modal run polled from a timer, progress in the status bar ---------------

    def invoke(self, context, event):
        self._fill_from_scene(context)
        if bpy.app.background or context.window is None:
            return self.execute(context)
        self._made = []
        try:
            self._queue = self._prepare(context)
        except Exception as e:
            self._error("", e)
            return {"CANCELLED"}
        self._count = len(self._queue)
        self._job = None
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        self._next(context)
        return {"RUNNING_MODAL"}

    def _next(self, context):
        self._job = None
        while self._queue and self._job is None:
            name = self._queue.pop(0)
            try:
                self._job = self._start(context, name)
            except Exception as e:
                self._error(name, e)
        self._status(context)

    def _status(self, context):
        """The status bar's text (of the workspace shown now: the user may switch meanwhile)."""
        shown = getattr(self, "_workspace", None)
        if shown is not None and shown != context.workspace:
            shown.status_text_set(None)
        self._workspace = context.workspace
        job = self._job
        if job is None:
            context.workspace.status_text_set(None)
            return
        k = self._count - len(self._queue)
        context.workspace.status_text_set(
            "tssr: %s (%d/%d), %d faces, %s — Esc to cancel"
            % (job.name, k, self._count, job.asked, job.status())
        )

    def _end(self, context):
        context.window_manager.event_timer_remove(self._timer)
        self._job = None
        self._status(context)
        return self._finish(context)

    def modal(self, context, event):
        if event.type == "ESC" and event.value == "PRESS":
            if self._job is not None:
                self._job.cancel()
                self.report({"WARNING"}, "Remesh with tssr: cancelled at %s" % self._job.name)
            self._job, self._queue = None, []
            return self._end(context)
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        job = self._job
        if job is not None and job.poll():
            try:
                self._collect(context, job)
            except Exception as e:
                self._error(job.name, e)
            self._next(context)
        else:
            self._status(context)
        if self._job is None:
            return self._end(context)
        return {"RUNNING_MODAL"}


def _draw_settings(layout, s):
    layout.use_property_split = True
    layout.use_property_decorate = False
    layout.prop(s, "face_mode", expand=True)
    if s.face_mode == "COUNT":
        layout.prop(s, "faces")
    else:
        layout.prop(s, "ratio")
    layout.prop(s, "seed")
    layout.prop(s, "steps")
    layout.prop(s, "fit")
    layout.prop(s, "orient")
    layout.prop(s, "candidates")
    layout.prop(s, "checkpoint")


class VIEW3D_PT_tssr(bpy.types.Panel):
    bl_label = "tssr remesh"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "tssr"

    def draw(self, context):
        _draw_settings(self.layout, context.scene.tssr_settings)
        self.layout.operator(OBJECT_OT_tssr_remesh.bl_idname, icon="MOD_REMESH")


def _menu(self, context):
    self.layout.separator()
    self.layout.operator(OBJECT_OT_tssr_remesh.bl_idname, icon="MOD_REMESH")


CLASSES = (TSSR_AddonPreferences, TSSR_Settings, OBJECT_OT_tssr_remesh, VIEW3D_PT_tssr)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.tssr_settings = PointerProperty(type=TSSR_Settings)
    bpy.types.VIEW3D_MT_object.append(_menu)


def unregister():
    bpy.types.VIEW3D_MT_object.remove(_menu)
    del bpy.types.Scene.tssr_settings
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
