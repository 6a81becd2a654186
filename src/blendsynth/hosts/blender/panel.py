"""The 3D viewport sidebar's "blendsynth" tab: layout only (``draw`` reads settings, does no work)."""

from __future__ import annotations

import bpy

from . import live
from .settings import panel_options


class _Sidebar:
    """Where the panels live: the 3D viewport's sidebar (N), tab "blendsynth"."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "blendsynth"


class BLENDSYNTH_PT_main(_Sidebar, bpy.types.Panel):
    """The training library, the sculpt, the result and Synthesize"""

    bl_idname = "BLENDSYNTH_PT_main"
    bl_label = "blendsynth"

    def draw(self, context: bpy.types.Context) -> None:
        s = context.scene.blendsynth
        col = self.layout.column()
        col.prop(s, "training_dir")
        col.prop(s, "training_collection")
        col.separator()
        col.prop(s, "sculpt")
        col.prop(s, "result")
        col.separator()
        col.operator("blendsynth.synthesize", icon="SHAPEKEY_DATA")
        row = col.row(align=True)
        row.operator("blendsynth.live", text="Live on", icon="PLAY").enable = True
        row.operator("blendsynth.live", text="Live off", icon="PAUSE").enable = False
        failed = live.error(context.scene)
        if failed:
            col.label(text=failed, icon="ERROR")
        col.operator("blendsynth.publish", icon="EXPORT")
        if s.legend:
            box = col.box()
            row = box.row(align=True)
            row.operator("blendsynth.show_composition", text="Characters", icon="GROUP_VCOL").mode = "CHARACTERS"
            row.operator("blendsynth.show_composition", text="Residual", icon="MOD_VERTEX_WEIGHT").mode = "RESIDUAL"
            for entry in s.legend:
                line = box.row()
                line.prop(entry, "colour", text="")
                line.label(text=entry.name)


class BLENDSYNTH_PT_options(_Sidebar, bpy.types.Panel):
    """The job's options, one row per option of blendsynth's option table"""

    bl_idname = "BLENDSYNTH_PT_options"
    bl_label = "Options"
    bl_parent_id = "BLENDSYNTH_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context: bpy.types.Context) -> None:
        s = context.scene.blendsynth
        col = self.layout.column()
        col.use_property_split = True
        for option in panel_options():
            col.prop(s, option.name)


CLASSES = (BLENDSYNTH_PT_main, BLENDSYNTH_PT_options)
