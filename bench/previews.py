"""Speed of the pictures: the 50-expression sheet of a 25,000-vertex face at 256x256
per cell, the other preview sheets, and 1024x1024 UV maps.

    python bench/previews.py
"""

from __future__ import annotations

import _fixtures  # noqa: F401  (tests/procedural.py on the path)
import os
import sys
import tempfile
import time

import numpy as np

from core import WORKLOADS, _expressions  # noqa: E402

from blendsynth import SynthOptions, compose  # noqa: E402
from blendsynth.images.maps import UVLayout, write_maps  # noqa: E402
from blendsynth.images.preview import PreviewData, write_previews  # noqa: E402
from blendsynth.images.raster import fan_triangles  # noqa: E402
from procedural import character_family, face_layout, random_params  # noqa: E402


def main() -> int:
    cfg = WORKLOADS["W1"]
    layout = face_layout(cfg["grid"], cfg["grid"], eyeballs=True, sphere_res=16)
    params = random_params(cfg["characters"], seed=3)
    chars, _ = character_family(layout, params)
    target = chars.neutrals.mean(axis=0)
    comp = compose(chars, target, SynthOptions())
    exprs = {e.name: e.offsets[chars.names[0]] for e in _expressions(layout, chars, params, cfg["expressions"])}
    topo = chars.topology
    corner_tris, _ = fan_triangles(topo.face_counts)
    tris = topo.face_indices[corner_tris]
    with tempfile.TemporaryDirectory() as out:
        only_exprs = PreviewData(topo, tris, target, expressions=exprs)
        t = time.perf_counter()
        files, _ = write_previews(only_exprs, out, size=256)
        t_expr = time.perf_counter() - t
        full = PreviewData(
            topo,
            tris,
            target,
            characters=list(chars.names),
            weights=comp.weights,
            residual=comp.residual,
            sculpt=target,
            training=dict(zip(chars.names, chars.neutrals)),
        )
        t = time.perf_counter()
        write_previews(full, out, size=256)
        t_rest = time.perf_counter() - t
        uv = np.zeros((topo.n_points, 2))
        n_face = len(layout.uv)
        uv[:n_face] = (layout.uv + 1) / 2
        t = time.perf_counter()
        write_maps(out, "Face", UVLayout(uv, tris, np.arange(topo.n_points)), comp.weights, comp.residual, list(chars.names), 1024)
        t_maps = time.perf_counter() - t
        sheet = [f for f in files if f.endswith("expressions.png")][0]
        print(
            f"PREVIEWS: {topo.n_points} vertices, {len(exprs)} expressions at 256x256 per cell\n"
            f"  expression sheet {t_expr:.2f} s ({t_expr / len(exprs) * 1000:.0f} ms per cell incl. labels and PNG, {os.path.getsize(sheet) / 1e6:.1f} MB)\n"
            f"  contact sheet + composition + residual ({2 * (cfg['characters'] + 2) + 4} cells) {t_rest:.2f} s\n"
            f"  1024x1024 maps (EXR with {cfg['characters'] + 3} channels + 2 PNG) {t_maps:.2f} s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
