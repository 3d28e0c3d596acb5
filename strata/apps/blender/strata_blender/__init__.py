"""Strata dynamic-texture models in Blender (docs/blender.md).

File → Import → Strata model (.glb): Blender's glTF importer brings in the mesh and its node tree, then the
``STRATA_dynamic_texture`` extension is rebuilt as a shader node graph into an Emission shader (:mod:`.nodes`), so
EEVEE and Cycles draw the captured appearance among ordinary objects. A light-dependent (relightable) model is
driven by the sun lamp "Strata light": turn it to relight. A ``STRATA_displacement`` map becomes true displacement
over adaptive subdivision (Cycles) or uniform subdivision (EEVEE). Runs inside Blender only (bpy, mathutils, numpy).
"""

from __future__ import annotations

bl_info = {
    "name": "Strata dynamic textures",
    "author": "Strata",
    "version": (0, 1, 0),
    "blender": (4, 2, 0),
    "location": "File > Import > Strata model (.glb)",
    "description": "Import Strata .glb models: view- or light-dependent dynamic textures, displacement maps",
    "category": "Import-Export",
}

try:  # the package's numpy modules (glb, cameras) are importable without Blender, for tests
    import bpy
    from bpy_extras.io_utils import ImportHelper
except ImportError:
    bpy = None

if bpy is not None:
    class ImportStrata(bpy.types.Operator, ImportHelper):
        """Import a Strata .glb model with its dynamic texture"""
        bl_idname = "import_scene.strata"
        bl_label = "Import Strata model"
        bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012 (Blender reads a plain set here, not an annotation)
        filename_ext = ".glb"
        filter_glob: bpy.props.StringProperty(default="*.glb", options={"HIDDEN"})

        def execute(self, context):
            from .glb import StrataFileError
            from .importer import import_model
            try:
                imported = import_model(context, self.filepath)
            except StrataFileError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            kind = [f"{imported.parameter}-dependent"] if imported.parameter else []
            kind += ["displaced"] if imported.displaced else []
            self.report({"INFO"}, f"imported {len(imported.objects)} objects ({', '.join(kind)})")
            return {"FINISHED"}

    def menu_import(self, context):
        self.layout.operator(ImportStrata.bl_idname, text="Strata model (.glb)")


def register() -> None:
    bpy.utils.register_class(ImportStrata)
    bpy.types.TOPBAR_MT_file_import.append(menu_import)


def unregister() -> None:
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    bpy.utils.unregister_class(ImportStrata)
