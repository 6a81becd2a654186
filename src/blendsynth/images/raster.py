"""A small vectorized triangle rasterizer (numpy only): z-buffer, barycentric interpolation.

Pixel (i, j) covers [i, i+1) x [j, j+1) and is sampled at its centre
(i + 0.5, j + 0.5); a centre exactly on an edge shared by two triangles goes
to one of them. There is no Python loop per triangle or per pixel: triangles
are grouped by the size of their pixel bounding box and every (triangle,
candidate pixel) pair of a group is tested at once, then the nearest fragment
wins each pixel (one lexsort).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Candidate (triangle, pixel) pairs tested per block, to bound memory.
_BLOCK = 2_000_000
#: Barycentric slack so that pixel centres on shared edges are not lost to rounding.
_EDGE_EPS = 1e-9


@dataclass(frozen=True)
class Fragments:
    """Which triangle covers each pixel and where.

    triangle : (h, w) int, -1 where no triangle covers the pixel centre
    bary : (h, w, 3) barycentric coordinates in that triangle (0 elsewhere)
    """

    triangle: np.ndarray
    bary: np.ndarray

    @property
    def covered(self) -> np.ndarray:
        return self.triangle >= 0

    def interpolate(self, tris: np.ndarray, values: np.ndarray) -> np.ndarray:
        """(h, w, k) per-vertex ``values`` (V, k) interpolated; 0 outside."""
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 1:
            values = values[:, None]
        h, w = self.triangle.shape
        out = np.zeros((h, w, values.shape[1]))
        m = self.covered
        t = tris[self.triangle[m]]  # (p, 3)
        b = self.bary[m]
        out[m] = np.einsum("pj,pjk->pk", b, values[t])
        return out


def rasterize(xy: np.ndarray, tris: np.ndarray, width: int, height: int, depth: np.ndarray | None = None) -> Fragments:
    """Rasterize triangles given in pixel coordinates.

    xy : (V, 2) x to the right, y down, in pixels
    tris : (T, 3) vertex indices
    depth : (V,) optional; the smallest interpolated depth wins a pixel
    """
    xy = np.asarray(xy, dtype=np.float64)
    tris = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    tri_img = np.full((height, width), -1, dtype=np.int64)
    bary_img = np.zeros((height, width, 3))
    if len(tris) == 0:
        return Fragments(tri_img, bary_img)
    a, b, c = xy[tris[:, 0]], xy[tris[:, 1]], xy[tris[:, 2]]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    lo = np.minimum(np.minimum(a, b), c)
    hi = np.maximum(np.maximum(a, b), c)
    x0 = np.clip(np.ceil(lo[:, 0] - 0.5), 0, width).astype(np.int64)
    x1 = np.clip(np.floor(hi[:, 0] - 0.5), -1, width - 1).astype(np.int64)
    y0 = np.clip(np.ceil(lo[:, 1] - 0.5), 0, height).astype(np.int64)
    y1 = np.clip(np.floor(hi[:, 1] - 0.5), -1, height - 1).astype(np.int64)
    bw, bh = x1 - x0 + 1, y1 - y0 + 1
    live = (bw > 0) & (bh > 0) & (np.abs(area2) > 1e-12)
    size = np.maximum(bw, bh)
    cls = np.where(live, np.ceil(np.log2(np.maximum(size, 1))).astype(np.int64), -1)
    pix_all, z_all, t_all, b_all = [], [], [], []
    z = None if depth is None else np.asarray(depth, dtype=np.float64)
    for k in np.unique(cls[cls >= 0]):
        side = 1 << int(k)
        ids = np.flatnonzero(cls == k)
        oy, ox = np.divmod(np.arange(side * side), side)
        per = max(1, _BLOCK // (side * side))
        for s in range(0, len(ids), per):
            t = ids[s : s + per]
            px = x0[t, None] + ox[None, :]
            py = y0[t, None] + oy[None, :]
            inside_box = (px <= x1[t, None]) & (py <= y1[t, None])
            cx, cy = px + 0.5, py + 0.5
            ta, tb, tc = a[t], b[t], c[t]
            inv = 1.0 / area2[t, None]
            wa = ((tb[:, 0, None] - cx) * (tc[:, 1, None] - cy) - (tb[:, 1, None] - cy) * (tc[:, 0, None] - cx)) * inv
            wb = ((tc[:, 0, None] - cx) * (ta[:, 1, None] - cy) - (tc[:, 1, None] - cy) * (ta[:, 0, None] - cx)) * inv
            wc = 1.0 - wa - wb
            ok = inside_box & (wa >= -_EDGE_EPS) & (wb >= -_EDGE_EPS) & (wc >= -_EDGE_EPS)
            if not ok.any():
                continue
            rows, cols = np.nonzero(ok)
            tt = t[rows]
            bb = np.stack([wa[rows, cols], wb[rows, cols], wc[rows, cols]], axis=1)
            pix_all.append(py[rows, cols] * width + px[rows, cols])
            t_all.append(tt)
            b_all.append(bb)
            if z is not None:
                z_all.append(np.einsum("pj,pj->p", bb, z[tris[tt]]))
    if not pix_all:
        return Fragments(tri_img, bary_img)
    pix = np.concatenate(pix_all)
    tri = np.concatenate(t_all)
    bar = np.concatenate(b_all)
    order = np.lexsort((np.concatenate(z_all), pix)) if z is not None else np.argsort(pix, kind="stable")
    pix, tri, bar = pix[order], tri[order], bar[order]
    first = np.concatenate([[True], pix[1:] != pix[:-1]])
    tri_img.reshape(-1)[pix[first]] = tri[first]
    bary_img.reshape(-1, 3)[pix[first]] = bar[first]
    return Fragments(tri_img, bary_img)


def fan_triangles(face_counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One fan triangulation of every face, in *corner* indices.

    Returns (T, 3) corner indices into face_indices, and (T,) the face of each triangle.
    """
    counts = np.asarray(face_counts, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    n_tri = np.maximum(counts - 2, 0)
    face = np.repeat(np.arange(len(counts)), n_tri)
    k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)  # 0..m-3 within its face
    base = starts[face]
    return np.stack([base, base + k + 1, base + k + 2], axis=1), face
