"""Batch at scale: 16 W1-sized recipes against one training set, serial ``convert`` vs ``batch --workers 2``.

The W1 training set (10 characters of ~25,000 points, 50 expressions, .usdc)
is built once as bench/e2e.py builds it, with 16 sculpts (different blends of
the characters) and one recipe stage per sculpt referencing the same training
assets. Then, in one run on this machine:
- serial: ``blendsynth convert`` on each recipe stage, one process after another
  (what a studio does without batch: every process re-reads the training set);
- batch: one ``blendsynth batch`` over the 16 stages with a LocalCluster of 2
  worker processes (each reads and prepares the training set once).
Target (issue 14): batch >= 1.6x faster on this 2-core machine; peak memory per
worker reported (from the batch's JSON report).

    python bench/batch.py [--recipes 16] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from pxr import Sdf, Usd, UsdGeom

import blendsynth.stage  # noqa: F401,E402  (registers the schemas: ApplyAPI below needs them)

from core import WORKLOADS  # noqa: E402
from e2e import build, write_stage  # noqa: E402


def points(path: str, prim: str) -> np.ndarray:
    stage = Usd.Stage.Open(path)  # held while its prims are read
    return np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath(prim)).GetPointsAttr().Get(), dtype=np.float64)


def recipe_stage(path: str, sculpt: str, training: list[str], output: str) -> None:
    layer = Sdf.Layer.CreateNew(path)
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageUpAxis(stage, "Y")
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    prim = stage.DefinePrim("/Sculpt")
    prim.GetReferences().AddReference(sculpt, "/Sculpt")
    stage.DefinePrim("/Training")
    targets = []
    for t in training:
        name = os.path.splitext(os.path.basename(t))[0]
        p = stage.DefinePrim(f"/Training/{name}")
        p.GetReferences().AddReference(t, f"/{name}")
        targets.append(p.GetPath())
    prim.ApplyAPI("BlendsynthRecipeAPI")
    prim.CreateRelationship("blendsynth:recipe:training").SetTargets(targets)
    prim.GetAttribute("blendsynth:recipe:output").Set(Sdf.AssetPath(output))
    stage.SetDefaultPrim(prim)
    layer.Save()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recipes", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    cfg = WORKLOADS["W1"]
    with tempfile.TemporaryDirectory() as folder:
        t = time.perf_counter()
        target, training = build(folder, cfg)
        stage = Usd.Stage.Open(target)
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Sculpt/Face"))
        base = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
        counts, indices = mesh.GetFaceVertexCountsAttr().Get(), mesh.GetFaceVertexIndicesAttr().Get()
        from blendsynth.geometry.topology import Topology

        topo = Topology.from_faces(np.asarray(counts), np.asarray(indices), len(base))
        neutrals = [points(p, f"/{os.path.splitext(os.path.basename(p))[0]}/Face") for p in training]
        rng = np.random.default_rng(11)
        stages = []
        for i in range(args.recipes):
            mix = rng.dirichlet(np.ones(len(neutrals)))
            sculpt = np.einsum("k,knc->nc", mix, np.stack(neutrals)) + 0.01 * rng.normal(size=base.shape)
            sp = os.path.join(folder, f"sculpt{i:02d}.usdc")
            write_stage(sp, "Sculpt", sculpt, topo)
            rp = os.path.join(folder, f"recipe{i:02d}.usda")
            recipe_stage(rp, sp, training, f"./serial/new{i:02d}.usdc")
            stages.append(rp)
        build_s = time.perf_counter() - t

        t = time.perf_counter()
        for rp in stages:
            res = subprocess.run([sys.executable, "-m", "blendsynth", "convert", rp, "--quiet"], capture_output=True, text=True)
            if res.returncode:
                print(res.stderr, file=sys.stderr)
                return 1
        serial = time.perf_counter() - t

        for rp in stages:  # the same recipes, written elsewhere
            text = open(rp).read().replace("@./serial/", "@./batch/")
            open(rp, "w").write(text)
        report = os.path.join(folder, "batch.json")
        t = time.perf_counter()
        res = subprocess.run(
            [sys.executable, "-m", "blendsynth", "batch", *stages, "--workers", str(args.workers), "--report", report, "--quiet"],
            capture_output=True,
            text=True,
        )
        parallel = time.perf_counter() - t
        if res.returncode:
            print(res.stderr, file=sys.stderr)
            return 1
        rep = json.load(open(report))
        reused = sum(r["cached_training"] for r in rep["recipes"])
        per = sorted(r["seconds"] for r in rep["recipes"])
        print(
            f"batch benchmark: {args.recipes} W1 recipes (25k points, 10 characters, 50 expressions), "
            f"one training set; stages built in {build_s:.1f} s; {os.cpu_count()} cores"
        )
        print(f"  serial convert, one process per recipe: {serial:6.1f} s ({serial / args.recipes:.2f} s per recipe)")
        print(
            f"  batch --workers {args.workers}:                  {parallel:6.1f} s ({parallel / args.recipes:.2f} s per recipe, "
            f"cluster start-up included); speed-up {serial / parallel:.2f}x (target >= 1.6x)"
        )
        print(
            f"  training set reused by {reused} of {args.recipes} tasks; task time median {per[len(per) // 2]:.2f} s "
            f"(first on a worker {per[-1]:.2f} s)"
        )
        for w, info in sorted(rep["workers"].items()):
            print(f"  worker {w}: peak RSS {info['peak_rss_mb']:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
