"""The whole speed table in one command: W1 and W2, the I/O floor, ratios and peak memory.

    python bench/speed.py [--pairs 5] [--no-w2]

- core: bench/core.py's W1 and W2 (composition with its stages and BP
  iterations, synthesis against its floor of one factorization plus one solve
  per shape, peak RSS), each in its own process;
- whole command on W1 (.usdc in and out, as bench/e2e.py builds it): the
  ``blendsynth synth`` process against an *I/O floor* process, a plain
  usd-core script that only reads every input (points and every blend shape's
  offsets) and writes one asset of the result's size; median of N interleaved
  pairs, so the machine's noise hits both alike.
Targets (issue 13): W1 process <= 2x its floor; W1 composition <= 0.4 s and
synthesis <= 0.4 s; W2 <= 10 s in total and <= 1.5 GB.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
from core import WORKLOADS  # noqa: E402
from e2e import build  # noqa: E402

FLOOR = r"""
import sys, numpy as np
from pxr import Usd, UsdGeom, UsdSkel, Vt, Sdf
out, inputs = sys.argv[1], sys.argv[2:]
meshes = []
for path in inputs:
    stage = Usd.Stage.Open(path)
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            m = UsdGeom.Mesh(prim)
            pts = np.asarray(m.GetPointsAttr().Get())
            counts, idx = m.GetFaceVertexCountsAttr().Get(), m.GetFaceVertexIndicesAttr().Get()
            shapes = [np.asarray(UsdSkel.BlendShape(stage.GetPrimAtPath(t)).GetOffsetsAttr().Get())
                      for t in UsdSkel.BindingAPI(prim).GetBlendShapeTargetsRel().GetTargets()]
            meshes.append((pts, counts, idx, shapes))
pts, counts, idx, shapes = meshes[0]
n_shapes = max(len(s) for *_, s in meshes)
stage = Usd.Stage.CreateNew(out)
mesh = UsdGeom.Mesh.Define(stage, "/New/Face")
mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
mesh.CreateFaceVertexCountsAttr(counts)
mesh.CreateFaceVertexIndicesAttr(idx)
for j in range(n_shapes):
    bs = UsdSkel.BlendShape.Define(stage, f"/New/Face/s{j}")
    bs.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(np.zeros_like(pts, dtype=np.float32) + j))
stage.GetRootLayer().Save()
"""


def core(name: str) -> dict:
    res = subprocess.run([sys.executable, os.path.join(HERE, "core.py"), "--child", name], capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def wall(cmd) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--no-w2", action="store_true")
    args = ap.parse_args(argv)
    rows = [core("W1")] + ([] if args.no_w2 else [core("W2")])
    with tempfile.TemporaryDirectory() as folder:
        target, training = build(folder, WORKLOADS["W1"])
        ours, floor = [], []
        for i in range(args.pairs):
            floor.append(wall([sys.executable, "-c", FLOOR, os.path.join(folder, f"floor{i}.usdc"), target, *training]))
            ours.append(
                wall(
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
                        os.path.join(folder, f"new{i}.usdc"),
                        "--quiet",
                    ]
                )
            )
    o, f = statistics.median(ours), statistics.median(floor)
    print(f"speed table, {time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores")
    print(
        f"{'workload':9s} {'points':>8s} {'chars':>5s} {'exprs':>5s} {'compose':>8s} {'BP it':>5s} {'synth':>7s} {'thr':>3s} "
        f"{'1 thr':>7s} {'floor':>7s} {'ratio':>6s} {'total':>7s} {'peak MB':>8s}"
    )
    for r in rows:
        total = r["compose_s"] + r["synthesis_s"]
        print(
            f"{r['workload']:9s} {r['vertices']:8d} {r['characters']:5d} {r['expressions']:5d} {r['compose_s']:8.2f} "
            f"{r['bp_iterations']:5d} {r['synthesis_s']:7.2f} {r['threads']:3d} {r['synthesis_one_thread_s']:7.2f} "
            f"{r['synthesis_floor_s']:7.2f} {r['synthesis_over_floor']:5.2f}x {total:7.2f} {r['peak_rss_mb']:8.0f}"
        )
    print(
        f"W1 whole command: blendsynth synth {o:.2f} s, I/O floor {f:.2f} s (median of {args.pairs} interleaved pairs): "
        f"{o / f:.2f}x (target <= 2x)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
