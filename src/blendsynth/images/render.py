"""Preview renders: orthographic, z-buffered, Gouraud-shaded with a key light (numpy only).

A face looks down +Z (Y up): the ``front`` view looks at it from +Z, the
``three_quarter`` view from 35 degrees to its left. Z-up assets are turned to
Y-up first. All cells of a sheet share one framing, so sizes compare.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.topology import Topology, vertex_normals
from .raster import rasterize

VIEWS = {"front": 0.0, "three_quarter": np.radians(35.0)}
#: Key light direction (towards the light) in view space, and the ambient term.
KEY_LIGHT = np.array([0.45, 0.55, 1.0]) / np.linalg.norm([0.45, 0.55, 1.0])
AMBIENT = 0.28
BACKGROUND = np.array([0.16, 0.17, 0.19])


def to_y_up(points: np.ndarray, up_axis: str) -> np.ndarray:
    if up_axis == "Z":
        return np.stack([points[:, 0], points[:, 2], -points[:, 1]], axis=1)
    return points


def view_rotation(view: str) -> np.ndarray:
    a = VIEWS[view]
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


@dataclass(frozen=True)
class Framing:
    """Maps view-space x, y to pixels: the same for every cell of a sheet."""

    centre: np.ndarray  # (2,) view-space centre
    scale: float  # pixels per unit
    size: int

    @classmethod
    def fit(cls, view_points: list[np.ndarray], size: int, margin: float = 0.06) -> Framing:
        allp = np.concatenate([p[:, :2] for p in view_points])
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        extent = float(max(hi - lo)) or 1.0
        return cls((lo + hi) / 2, size * (1 - 2 * margin) / extent, size)

    def pixels(self, p: np.ndarray) -> np.ndarray:
        xy = (p[:, :2] - self.centre) * self.scale
        return np.stack([xy[:, 0] + self.size / 2, self.size / 2 - xy[:, 1]], axis=1)


def view_points(points: np.ndarray, up_axis: str, view: str, centre: np.ndarray) -> np.ndarray:
    """Points in view space (x right, y up, z toward the viewer), turned about ``centre``."""
    p = to_y_up(np.asarray(points, dtype=np.float64), up_axis) - centre
    return p @ view_rotation(view).T


@dataclass(frozen=True)
class Skin:
    """A diffuse texture on the rendered triangles: corner_uv (T, 3, 2) the UVs of each triangle's
    corners; image (T,) which of ``images`` (h, w, 3) each triangle shows, -1 for none (its colour)."""

    corner_uv: np.ndarray
    image: np.ndarray
    images: tuple


def render(
    vpoints: np.ndarray,
    topology: Topology,
    tris: np.ndarray,
    colours: np.ndarray,
    framing: Framing,
    shade: bool = True,
    skin: Skin | None = None,
) -> np.ndarray:
    """(size, size, 4) RGBA image of the mesh; alpha 0 where nothing is drawn.

    vpoints : (n, 3) view-space points; tris : (T, 3) vertex indices;
    colours : (n, 3) per-vertex albedo (or (3,) for one colour); skin : a texture
    that gives the albedo of the triangles it covers instead
    """
    n = len(vpoints)
    col = np.broadcast_to(np.asarray(colours, dtype=np.float64), (n, 3))
    light = np.ones(n)
    if shade:
        normals = vertex_normals(vpoints, topology)
        lambert = np.abs(normals @ KEY_LIGHT)  # two-sided: orientation of assets varies
        light = AMBIENT + (1 - AMBIENT) * lambert
        col = col * light[:, None]
    xy = framing.pixels(vpoints)
    frags = rasterize(xy, tris, framing.size, framing.size, depth=-vpoints[:, 2])
    rgb = frags.interpolate(tris, col)
    if skin is not None:
        from .maps import sample_bilinear

        m = frags.covered
        t = frags.triangle[m]
        b = frags.bary[m]
        uv = np.einsum("pj,pjk->pk", b, skin.corner_uv[t])
        lit = frags.interpolate(tris, light[:, None])[m][:, 0]
        which = skin.image[t]
        shown = rgb[m]
        for j, img in enumerate(skin.images):
            sel = which == j
            if sel.any():
                shown[sel] = sample_bilinear(img, uv[sel] % 1.0)[:, :3] * lit[sel, None]
        rgb[m] = shown
    out = np.zeros((framing.size, framing.size, 4))
    out[..., :3] = np.where(frags.covered[..., None], rgb, BACKGROUND)
    out[..., 3] = frags.covered
    return out
