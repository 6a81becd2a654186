"""Preview sheets a TD can look at: contact sheet, composition, expressions, residual.

Everything is drawn with the rasterizer of ``render``; labels are drawn with
OpenImageIO's text rendering and simply left out (with a note) on a machine
without fonts.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from dataclasses import dataclass, field

import numpy as np

from ..geometry.topology import Topology
from ..palette import blended_colours, character_colour, heat
from . import oiio
from .render import Framing, Skin, render, to_y_up, view_points

LABEL_HEIGHT = 24
FONT_SIZE = 15
SHEET_BACKGROUND = np.array([0.93, 0.93, 0.92])
TEXT = (0.1, 0.1, 0.1)
CLAY = np.array([0.78, 0.74, 0.70])


@dataclass
class PreviewData:
    """What the previews show (plain arrays; the stage layer fills it in)."""

    topology: Topology
    tris: np.ndarray
    neutral: np.ndarray
    up_axis: str = "Y"
    characters: list[str] = field(default_factory=list)
    weights: np.ndarray | None = None
    residual: np.ndarray | None = None
    sculpt: np.ndarray | None = None
    training: MutableMapping[str, np.ndarray] = field(default_factory=dict)
    expressions: MutableMapping[str, np.ndarray] = field(default_factory=dict)  # name -> offsets
    compare: MutableMapping[str, np.ndarray] = field(default_factory=dict)  # name -> a training character's shape (points)
    compare_name: str = ""
    skins: MutableMapping[str, Skin] = field(default_factory=dict)  # "synthesized" or a training name -> its diffuse texture


class Sheet:
    """A grid of labelled cells."""

    def __init__(self, cells: list[tuple[np.ndarray, str]], columns: int, title: str = ""):
        self.cells, self.columns, self.title = cells, max(1, columns), title

    def image(self) -> tuple[np.ndarray, bool]:
        size = self.cells[0][0].shape[0]
        rows = (len(self.cells) + self.columns - 1) // self.columns
        top = LABEL_HEIGHT if self.title else 0
        out = np.ones((top + rows * (size + LABEL_HEIGHT), self.columns * size, 3)) * SHEET_BACKGROUND
        texts = []
        if self.title:
            texts.append((6, FONT_SIZE + 3, self.title, FONT_SIZE, TEXT))
        for i, (img, label) in enumerate(self.cells):
            r, c = divmod(i, self.columns)
            y, x = top + r * (size + LABEL_HEIGHT), c * size
            out[y : y + size, x : x + size] = img[..., :3] * img[..., 3:4] + (1 - img[..., 3:4]) * img[..., :3]
            texts.append((x + 6, y + size + FONT_SIZE + 3, label, FONT_SIZE, TEXT))
        labelled = oiio.draw_text(out, texts)
        return out, labelled


def _cells(data, shapes, colours, view, size, shade=True, recentre=True, skins=None):
    """Render shapes with one shared framing; ``recentre`` puts each at the first's centre
    (characters may stand anywhere in space; expressions should not be moved); ``skins``:
    a texture (or None) per shape."""
    centre = to_y_up(shapes[0], data.up_axis).mean(axis=0)
    if recentre:
        shapes = [p - p.mean(axis=0) + shapes[0].mean(axis=0) for p in shapes]
    vps = [view_points(p, data.up_axis, view, centre) for p in shapes]
    framing = Framing.fit(vps, size)
    skins = skins or [None] * len(shapes)
    return [render(vp, data.topology, data.tris, col, framing, shade, sk) for vp, col, sk in zip(vps, colours, skins)]


def _legend_row(size: int, count: int) -> int:
    """Pixels per legend entry: 18 to 28, fitting ``count`` entries in a cell."""
    return max(18, min(28, size // max(1, count + 1)))


def legend(names: list[str], size: int) -> np.ndarray:
    """A cell listing each character's palette colour (the text is drawn by the sheet's caller)."""
    img = np.ones((size, size, 4))
    img[..., :3] = SHEET_BACKGROUND
    row = _legend_row(size, len(names))
    for j in range(len(names)):
        y = 8 + j * row
        img[y : y + row - 6, 8 : 8 + row - 6, :3] = character_colour(j)
    return img


def colour_bar(size: int, width: int = 28) -> np.ndarray:
    img = np.ones((size, size, 4))
    img[..., :3] = SHEET_BACKGROUND
    margin = max(2, min(20, size // 8))  # small cells (the 32-pixel minimum) keep a bar
    width = min(width, size - 2 * margin)
    t = np.linspace(1, 0, size - 2 * margin)
    img[margin : size - margin, margin : margin + width, :3] = heat(t, 1.0)[:, None, :]
    return img


#: A sheet made: (file name, image, whether its labels were drawn).
_Made = tuple[str, np.ndarray, bool]


def write_previews(data: PreviewData, out_dir: str, size: int = 256) -> tuple[list[str], list[str]]:
    """Write the sheets into ``out_dir``; returns (files, notes)."""
    files, notes = [], []
    labelled_all = True
    for make in (_contact_sheet, _composition_sheet, _expressions_sheet, _residual_sheet):
        made = make(data, size)
        if made is None:  # (nothing of the kind to show)
            continue
        name, sheet_img, labelled = made
        labelled_all &= labelled
        path = os.path.join(out_dir, name)
        oiio.write_image(path, sheet_img, ["R", "G", "B"], bits="uint8")
        files.append(path)
    if not labelled_all:
        notes.append("no font available to OpenImageIO: the preview images carry no text labels")
    return files, notes


def _contact_sheet(data: PreviewData, size: int) -> _Made:
    """1. contact sheet: sculpt, synthesized neutral, training characters; front and three-quarter."""
    shapes, labels = [], []
    if data.sculpt is not None:
        shapes.append(data.sculpt)
        labels.append("sculpt")
    shapes.append(data.neutral)
    labels.append("synthesized")
    for name, pts in data.training.items():
        shapes.append(pts)
        labels.append(name)
    cells: list[tuple[np.ndarray, str]] = []
    skins = [data.skins.get(lab) for lab in labels]  # with their diffuse textures where they have them
    for view in ("front", "three_quarter"):
        imgs = _cells(data, shapes, [CLAY] * len(shapes), view, size, skins=skins)
        cells += list(zip(imgs, [f"{lab} ({'front' if view == 'front' else '3/4'})" for lab in labels]))
    return ("contact_sheet.png", *Sheet(cells, len(shapes), "sculpt, result and training characters").image())


def _composition_sheet(data: PreviewData, size: int) -> _Made | None:
    """2. composition: the neutral coloured by character, with a legend."""
    if data.weights is None:
        return None
    col = blended_colours(data.weights)
    imgs = [_cells(data, [data.neutral], [col], v, size)[0] for v in ("front", "three_quarter")]
    leg = legend(data.characters, size)
    sheet = Sheet([(imgs[0], "front"), (imgs[1], "3/4"), (leg, "characters")], 3, "which character is where")
    img, ok = sheet.image()
    row = _legend_row(size, len(data.characters))
    ok &= oiio.draw_text(
        img, [(2 * size + 14 + row, LABEL_HEIGHT + 8 + j * row + row - 10, n, FONT_SIZE, TEXT) for j, n in enumerate(data.characters)]
    )
    return "composition.png", img, ok


def _expressions_sheet(data: PreviewData, size: int) -> _Made | None:
    """3. expressions, each (optionally) beside the same expression of a training character."""
    if not data.expressions:
        return None
    names = list(data.expressions)
    shapes = [data.neutral + data.expressions[n] for n in names]
    labels = list(names)
    if data.compare:
        both, both_labels = [], []
        for n, s in zip(names, shapes):
            both.append(s)
            both_labels.append(n)
            if n in data.compare:
                both.append(data.compare[n])
                both_labels.append(f"{n} ({data.compare_name})")
        shapes, labels = both, both_labels
    imgs = _cells(data, shapes, [CLAY] * len(shapes), "front", size, recentre=False)
    columns = int(np.ceil(np.sqrt(len(imgs) * 1.5)))
    if data.compare:
        columns += columns % 2
    title = "expressions" + (f" (beside {data.compare_name}'s)" if data.compare else "")
    return ("expressions.png", *Sheet(list(zip(imgs, labels)), columns, title).image())


def _residual_sheet(data: PreviewData, size: int) -> _Made | None:
    """4. residual of the fit on the neutral, with a colour bar."""
    if data.residual is None:
        return None
    top = float(np.percentile(data.residual, 99)) or 1.0
    col = heat(data.residual, top)
    imgs = [_cells(data, [data.neutral], [col], v, size, shade=False)[0] for v in ("front", "three_quarter")]
    bar = colour_bar(size)
    img, ok = Sheet([(imgs[0], "front"), (imgs[1], "3/4"), (bar, "residual")], 3, "residual of the fit (scene units)").image()
    ok &= oiio.draw_text(
        img,
        [
            (2 * size + 56, LABEL_HEIGHT + 30, f"{top:.3g} (99th pct)", FONT_SIZE, TEXT),
            (2 * size + 56, LABEL_HEIGHT + size - 20, "0", FONT_SIZE, TEXT),
        ],
    )
    return "residual.png", img, ok
