"""End to end through the real command on W1, read from and written to .usdc.

W1: ~25,000-vertex face (plus two eyeball components), 10 characters, 50
expressions (sparse UsdSkel BlendShapes). The stages are generated once into a
temporary folder, then ``blendsynth synth`` runs in a subprocess (wall time,
interpreter and USD start-up included) with ``--report``, whose timings give
the share spent reading and writing USD versus computing.

    python bench/e2e.py
"""

from __future__ import annotations

import _fixtures  # noqa: F401  (tests/procedural.py on the path)
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from pxr import Kind, Sdf, Usd, UsdGeom, UsdSkel, Vt

from core import WORKLOADS, _expressions  # noqa: E402


def write_stage(path, name, points, topo, expressions=(), *, dense=False, inbetween=False, uv=None, skel_root=False):
    """A character stage: one Mesh ``/<name>/Face`` and its expressions ((name, offsets) pairs) as
    BlendShapes, sparse (pointIndices of the moving points) unless ``dense``, each with an inbetween
    "half" at 0.5 when ``inbetween``; ``uv``: (n, 2) written as primvars:st; a SkelRoot root if ``skel_root``."""
    stage = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(stage, "Y")
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    root = (UsdSkel.Root if skel_root else UsdGeom.Xform).Define(stage, f"/{name}")
    Usd.ModelAPI(root.GetPrim()).SetKind(Kind.Tokens.component)
    stage.SetDefaultPrim(root.GetPrim())
    mesh = UsdGeom.Mesh.Define(stage, f"/{name}/Face")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(topo.face_counts.astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(topo.face_indices.astype(np.int32)))
    if uv is not None:
        pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
        pv.Set(Vt.Vec2fArray.FromNumpy(uv.astype(np.float32)))
    names, targets = [], []
    for e_name, off in expressions:
        bs = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(e_name))
        vals = off
        if not dense:
            moving = np.flatnonzero(np.any(off != 0, axis=1))
            bs.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(moving.astype(np.int32)))
            vals = off[moving]
        bs.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(vals.astype(np.float32)))
        if inbetween:
            ib = bs.CreateInbetween("half")
            ib.SetWeight(0.5)
            ib.SetOffsets(Vt.Vec3fArray.FromNumpy((0.4 * vals).astype(np.float32)))
        names.append(e_name)
        targets.append(bs.GetPath())
    if names:
        b = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        b.CreateBlendShapesAttr(Vt.TokenArray(names))
        b.CreateBlendShapeTargetsRel().SetTargets(targets)
    stage.GetRootLayer().Save()


def mesh_points(path: str) -> np.ndarray:
    """(n, 3) the first Mesh's points of a stage."""
    stage = Usd.Stage.Open(path)
    mesh = next(UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    return np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)


def save_points(path: str, points: np.ndarray) -> None:
    """Save ``points`` as the first Mesh's points of the stage at ``path`` (a sculptor's save)."""
    stage = Usd.Stage.Open(path)
    mesh = next(UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    stage.GetRootLayer().Save()


def build(folder: str, cfg: dict) -> tuple[str, list[str]]:
    from procedural import character_family, face_layout, random_params

    layout = face_layout(cfg["grid"], cfg["grid"], eyeballs=True, sphere_res=16)
    params = random_params(cfg["characters"], seed=3)
    chars, _ = character_family(layout, params)
    per_char = {c: [] for c in chars.names}
    for e in _expressions(layout, chars, params, cfg["expressions"]):
        for c in chars.names:
            per_char[c].append((e.name, e.offsets[c]))
    paths = []
    for k, c in enumerate(chars.names):
        p = os.path.join(folder, f"{c}.usdc")
        write_stage(p, c, chars.neutrals[k], chars.topology, per_char[c])
        paths.append(p)
    rng = np.random.default_rng(5)
    mix = rng.dirichlet(np.ones(cfg["characters"]))
    sculpt = np.einsum("k,knc->nc", mix, chars.neutrals) + 0.01 * rng.normal(size=chars.neutrals.shape[1:])
    target = os.path.join(folder, "sculpt.usdc")
    write_stage(target, "Sculpt", sculpt, chars.topology)
    return target, paths


def main() -> int:
    cfg = WORKLOADS["W1"]
    with tempfile.TemporaryDirectory() as folder:
        t = time.perf_counter()
        target, training = build(folder, cfg)
        t_build = time.perf_counter() - t
        out = os.path.join(folder, "New.usdc")
        report = os.path.join(folder, "report.json")
        t = time.perf_counter()
        res = subprocess.run(
            [
                sys.executable,
                "-m",
                "blendsynth",
                "synth",
                "--target",
                target,
                "--training",
                *training,
                "--output",
                out,
                "--report",
                report,
                "--quiet",
            ],
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - t
        if res.returncode:
            print(res.stderr, file=sys.stderr)
            return 1
        r = json.load(open(report))
        tm = r["timings"]
        inside = tm["total"]
        io = tm["read"] + tm["read_expressions"] + tm["author_expressions"] + tm["write"]
        size_in = sum(os.path.getsize(p) for p in training) / 1e6
        print(
            f"E2E W1: {r['points']} points, {len(r['characters'])} characters, {len(r['expressions'])} expressions "
            f"({size_in:.1f} MB of .usdc in, {os.path.getsize(out) / 1e6:.1f} MB out; stages built in {t_build:.1f} s)\n"
            f"  wall (subprocess, start-up included) {wall:.2f} s; inside the command {inside:.2f} s\n"
            f"  read neutrals {tm['read']:.2f} s, compose {tm['compose']:.2f} s, read expressions {tm['read_expressions']:.2f} s, "
            f"synthesize {tm['synthesize']:.2f} s, author expressions {tm['author_expressions']:.2f} s, save {tm['write']:.2f} s\n"
            f"  USD reading + writing {io / inside * 100:.0f}% of the command, computing {(inside - io) / inside * 100:.0f}%; "
            f"interpreter + imports {(wall - inside) / wall * 100:.0f}% of wall"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
