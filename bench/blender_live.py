"""blendsynth's live mode in Blender, from a sculpt edit to the result in the scene (issue 40 item 4).

    python bench/blender_live.py [--case W1|small] [--repeats 3]

Needs the bpy wheel in this Python (blendsynth[blender]); Blender runs in this process, headless.
The case's stages are built as bench/e2e.py builds them (W1: 25k points, 10 characters, 50
expressions); the sculpt is imported with Blender's USD importer, the library is the training
folder, and live is turned on. Each edit (a local one, the nose, and a broad one, the face a
little wider, as bench/watch_latency.py makes them; each then undone) is written into the sculpt's
mesh with ``foreach_set``, and ``blendsynth.hosts.blender.live``'s timer step runs as Blender's timer
would (every 20 ms); timed from the edit to the quick answer in the scene and to the exact one,
and every step's own time (the longest is how long blendsynth held Blender's UI thread).
Targets (W1, this 2-core machine): quick <= 0.5 s, exact <= 1.5 s, every tick <= 50 ms. Also printed:
the worker's wall clock and CPU time per solve (on a shared machine the latencies are the CPU
time stretched by the load; the CPU time is what blendsynth costs).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
import _fixtures  # noqa: E402,F401  (tests/procedural.py, for e2e.build)
from e2e import build  # noqa: E402
from watch_latency import _edits  # noqa: E402

CASES = {"W1": dict(grid=158, characters=10, expressions=50), "small": dict(grid=40, characters=4, expressions=5)}


def _until(live, context, generation: int, exact: bool, t0: float, timeout: float = 300.0) -> float:
    """Run timer steps every TICK_SECONDS until answer ``generation`` (exact or quick) is applied; seconds from t0."""
    from blendsynth.hosts.blender.live import TICK_SECONDS

    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        live.step(context)
        if live.worker.error:
            raise SystemExit(live.worker.error)
        if any(g == generation and e >= exact for g, e, _ in live.applied):
            return time.perf_counter() - t0
        time.sleep(TICK_SECONDS)
    raise SystemExit(f"no {'exact' if exact else 'quick'} answer for edit {generation} in {timeout:.0f} s")


def _restart(live, context, settings) -> None:
    """A change of the panel's options while live is on (the smoothness, as a dragged slider lets
    go): the ticks until its session restarted and its exact answer is in the scene, timed alone
    (a restart writes the sculpt's stage on the main thread)."""
    from blendsynth.hosts.blender.live import TICK_SECONDS

    live.ticks.clear()
    live.tick_cpu.clear()
    restarts, t0 = live.restarts, time.perf_counter()
    settings.alpha = settings.alpha * 1.5
    while live.restarts == restarts:
        live.step(context)
        time.sleep(TICK_SECONDS)
    applied = len(live.applied)
    while not any(e for _, e, _ in live.applied[applied:]):
        live.step(context)
        if live.worker.error:
            raise SystemExit(live.worker.error)
        time.sleep(TICK_SECONDS)
    ticks = np.array(live.ticks)
    print(
        f"  an option changed: its exact answer in the scene {time.perf_counter() - t0:.2f} s after the change "
        f"(0.3 s of it the settle), {len(ticks)} ticks, longest {1000 * ticks.max():.1f} ms wall "
        f"({1000 * max(live.tick_cpu):.1f} ms of the main thread's CPU)"
    )


def run(case: str, repeats: int) -> None:
    import bpy

    from blendsynth.hosts.blender import addon
    from blendsynth.hosts.blender import live as live_mode

    with tempfile.TemporaryDirectory() as folder:
        library = os.path.join(folder, "library")
        os.makedirs(library)
        target, training = build(library, CASES[case])
        sculpt_file = os.path.join(folder, "sculpt.usdc")
        os.replace(target, sculpt_file)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        addon.register()
        try:
            before = set(bpy.data.objects)
            bpy.ops.wm.usd_import(filepath=sculpt_file)
            sculpt = next(o for o in bpy.data.objects if o not in before and o.type == "MESH")
            settings = bpy.context.scene.blendsynth
            settings.sculpt, settings.training_dir = sculpt, library
            n = len(sculpt.data.vertices)
            base = np.empty(3 * n, dtype=np.float32)
            sculpt.data.vertices.foreach_get("co", base)
            base = base.reshape(n, 3).astype(np.float64)
            t = time.perf_counter()
            live = live_mode.enable(bpy.context)
            first = _until(live, bpy.context, 1, True, t)
            print(f"live on {case} ({n:,} points): first exact answer in the scene {first:.2f} s (reads the library)")
            edits = _edits(base)
            times = {k: {"quick": [], "exact": []} for k in edits}
            live.ticks.clear()
            live.tick_cpu.clear()
            for _ in range(repeats):
                for kind, edited in edits.items():
                    for pts in (edited, base):
                        sculpt.data.vertices.foreach_set("co", pts.astype(np.float32).ravel())
                        sculpt.data.update()
                        live.dirty = True  # what the depsgraph handler does after a stroke
                        t0 = time.perf_counter()
                        generation = live.worker.generation + 1
                        times[kind]["quick"].append(_until(live, bpy.context, generation, False, t0))
                        times[kind]["exact"].append(_until(live, bpy.context, generation, True, t0))
            for kind, tt in times.items():
                q, e = np.array(tt["quick"]), np.array(tt["exact"])
                print(
                    f"  {kind:5s} edit: quick in the scene {q.min():.2f} / {np.median(q):.2f} s, "
                    f"exact {e.min():.2f} / {np.median(e):.2f} s (best / median of {len(q)})"
                )
            for exact in (False, True):
                solves = np.array([(w, c) for e, w, c in live.solves[1:] if e == exact])
                print(
                    f"  the worker's {'exact' if exact else 'quick'} solves (with their arrays): median {np.median(solves[:, 0]):.2f} s "
                    f"wall, {np.median(solves[:, 1]):.2f} s of the process's CPU (load average {os.getloadavg()[0]:.1f})"
                )
            for what, values in (("wall clock", live.ticks), ("main thread's CPU", live.tick_cpu)):
                ticks = np.array(values)
                print(
                    f"  main-thread ticks ({what}): {len(ticks)}, longest {1000 * ticks.max():.1f} ms, "
                    f"99th percentile {1000 * np.quantile(ticks, 0.99):.1f} ms, median {1000 * np.median(ticks):.2f} ms"
                )
            _restart(live, bpy.context, settings)
            print("  targets (W1): quick <= 0.5 s, exact <= 1.5 s, every tick <= 50 ms")
            live_mode.disable_all()
        finally:
            addon.unregister()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(CASES), default="W1")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"Blender live ({time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores)")
    run(args.case, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
