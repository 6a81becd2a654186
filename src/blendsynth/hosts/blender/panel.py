"""The 3D viewport sidebar's "blendsynth" tab: layout only (``draw`` reads settings and live's state; its
only work: a legend swatch's icon, made once per colour, and while live is on a timer that redraws
the sidebar, so live's line follows its state)."""

from __future__ import annotations

from collections.abc import Sequence

import bpy

from . import live
from .settings import inf_toggle, panel_options, refused_value
from .words import artist_line, live_failed_line


class _Sidebar:
    """Where the panels live: the 3D viewport's sidebar (N), tab "blendsynth"."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "blendsynth"


def live_state(scene: bpy.types.Scene) -> tuple[str, str]:
    """(the line, its icon) saying whether live follows the scene's sculpt and what it does:
    off, solving, waiting for an edit, or failed (the error's line, in the artist's words)."""
    failed = live.error(scene)
    if failed:
        return live_failed_line(failed, scene.blendsynth), "ERROR"
    on = live.get(scene)
    if on is None:
        return "Live is off", "PAUSE"
    if on.held is not None:  # the result in Edit Mode: its answer waits
        return f"Live: {artist_line(on.held.removeprefix('live: '), scene.blendsynth)}", "INFO"
    if on.dirty or not on.worker.idle():  # an edit not yet read, points being solved, or answers to apply
        return "Live: solving...", "TIME"
    return "Live: up to date, waiting for an edit of the sculpt", "REC"


#: the legend's swatches: one generated icon per colour (a label's icon, which no click edits)
_ICONS: dict[str, bpy.utils.previews.ImagePreviewCollection] = {}
#: the swatches' size in pixels
ICON_SIZE = 16


def legend_icon(colour: Sequence[float]) -> int:
    """The icon (its ``icon_value``) of a legend swatch of ``colour`` (r, g, b in 0..1), made
    the first time it is asked for; 0 where Blender has no icons (without a window)."""
    import bpy.utils.previews

    icons = _ICONS.get("legend")
    if icons is None:
        icons = _ICONS["legend"] = bpy.utils.previews.new()
    rgb = tuple(round(float(c), 6) for c in colour[:3])
    key = "#" + "".join(f"{round(255 * c):02x}" for c in rgb)
    if key not in icons:
        icon = icons.new(key)
        icon.icon_size = (ICON_SIZE, ICON_SIZE)
        icon.icon_pixels_float = [*rgb, 1.0] * (ICON_SIZE * ICON_SIZE)
    return icons[key].icon_id


#: how often the sidebar is redrawn while live is on, so its line follows live's state (Blender
#: redraws the sidebar on its own only when the pointer moves over it)
REDRAW_SECONDS = 0.25


def redraw_while_live() -> float | None:
    """The timer that redraws every 3D viewport's sidebar; runs again while a scene is live."""
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                for region in area.regions:
                    if region.type == "UI":
                        region.tag_redraw()
    return REDRAW_SECONDS if any(live.get(scene) is not None for scene in bpy.data.scenes) else None


def _follow_live(scene: bpy.types.Scene) -> None:
    if live.get(scene) is not None and not bpy.app.timers.is_registered(redraw_while_live):
        bpy.app.timers.register(redraw_while_live, first_interval=REDRAW_SECONDS)


def clear() -> None:
    """Free the legend's icons and stop the redraw timer (unregister; again: nothing to do)."""
    import bpy.utils.previews

    for icons in _ICONS.values():
        bpy.utils.previews.remove(icons)
    _ICONS.clear()
    if bpy.app.timers.is_registered(redraw_while_live):
        bpy.app.timers.unregister(redraw_while_live)


def draw_legend(box: bpy.types.UILayout, s: bpy.types.PropertyGroup) -> None:
    """The composition's buttons and each character of the result with its colour: a label's
    icon, not a colour field (the palette's colours are not the artist's to edit)."""
    row = box.row(align=True)
    row.operator("blendsynth.show_composition", text="Characters", icon="GROUP_VCOL").mode = "CHARACTERS"
    row.operator("blendsynth.show_composition", text="Residual", icon="MOD_VERTEX_WEIGHT").mode = "RESIDUAL"
    for entry in s.legend:
        icon = legend_icon(entry.colour)
        if icon:
            box.label(text=entry.name, icon_value=icon)
        else:  # no icons without a window (the bpy module): the name alone
            box.label(text=entry.name, icon="BLANK1")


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
        text, icon = live_state(context.scene)
        col.label(text=text, icon=icon)
        _follow_live(context.scene)
        col.operator("blendsynth.publish", icon="EXPORT")
        if s.legend:
            draw_legend(col.box(), s)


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
            refused = refused_value(s, option)
            row = col.row(align=True)
            row.alert = refused is not None  # (Blender draws the field red)
            toggle = inf_toggle(option)
            field = row.row(align=True)
            field.active = not (toggle and getattr(s, toggle))  # (greyed while its inf toggle is on)
            field.prop(s, option.name)
            if toggle:
                row.prop(s, toggle, toggle=True)
            if refused:
                col.label(text=refused, icon="ERROR")


CLASSES = (BLENDSYNTH_PT_main, BLENDSYNTH_PT_options)
