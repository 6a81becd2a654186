"""`blendsynth watch` from save to file: the quick result, then the exact one (issue 27).

    python bench/watch_latency.py [--repeats 3]

Two cases, built as bench/e2e.py builds its stages:
- W1: 25k points, 10 characters, 50 expressions;
- the hidden-size case: ~12k points, 8 characters, 7 expressions.
For each, the watch loop runs in this process (a thread, as `blendsynth watch`
runs it) and the sculpt is saved with a local edit (the nose) and a broad one
(the face a little wider), alternately; each save is timed, from the moment
the saved file is on disk, to the line saying the quick result is on disk and
to the line saying the exact one is. The file
left after the last save is compared with `blendsynth synth` of that sculpt
(bytes). Best and median of the repeats; one run, this machine.
Targets (W1): quick on disk <= 0.5 s, exact on disk <= 1.5 s; the hidden-size
case's first new file no slower than 0.57-0.60 s.
"""

from __future__ import annotations

import argparse
import os
import queue
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
from e2e import build, mesh_points, save_points  # noqa: E402

CASES = {
    "W1": dict(grid=158, characters=10, expressions=50),
    "hidden-size": dict(grid=110, characters=8, expressions=7),
}


def _edits(base):
    diag = float(np.linalg.norm(np.ptp(base, axis=0)))
    front = base[:, 2] > np.quantile(base[:, 2], 0.95)
    r = np.linalg.norm(base - base[front].mean(axis=0), axis=1) / (0.1 * diag)
    local = base + (0.02 * diag * np.clip(1 - r**2, 0, None) ** 2)[:, None] * np.array([0.0, 0.0, 1.0])
    x = (base[:, 0] - base[:, 0].mean()) / np.ptp(base[:, 0])
    broad = base.copy()
    broad[:, 0] += 0.01 * diag * np.sin(np.pi * x)
    return {"local": local, "broad": broad}


def run_case(name: str, cfg: dict, repeats: int) -> dict:
    from blendsynth.options import JobOptions, SynthOptions
    from blendsynth.hosts.watch import watch_and_resolve

    with tempfile.TemporaryDirectory() as folder:
        target, training = build(folder, cfg)
        out = os.path.join(folder, "out", "New.usdc")
        lines: queue.Queue = queue.Queue()
        stop = threading.Event()
        thread = threading.Thread(
            target=watch_and_resolve,
            args=(target, training, out, SynthOptions(), JobOptions()),
            kwargs=dict(say=lambda line: lines.put((time.perf_counter(), line)), debounce_ms=100, stop=stop),
            daemon=True,
        )
        thread.start()

        inside = {"quick result": [], "exact result": []}  # the loop's own time, from noticing the save

        def wait(text):
            while True:
                t, line = lines.get(timeout=120)
                if line.startswith("error"):
                    raise RuntimeError(line)
                if text in line:
                    if text in inside:
                        inside[text].append(float(line.split(" in ", 1)[1].split(" s", 1)[0]))
                    return t

        wait("watching")
        base = mesh_points(target)
        edits = _edits(base)
        quick, exact = {"local": [], "broad": []}, {"local": [], "broad": []}
        for _ in range(repeats):
            for kind in ("local", "broad"):
                for pts in (edits[kind], base):  # the edit, then back (both timed as that kind)
                    save_points(target, pts)
                    t0 = time.perf_counter()  # the save is done: the file is on disk from here
                    quick[kind].append(wait("quick result") - t0)
                    exact[kind].append(wait("exact result") - t0)
        save_points(target, edits["broad"])
        wait("exact result")
        stop.set()
        thread.join(timeout=60)
        watched = open(out, "rb").read()
        farm = os.path.join(folder, "farm", "New.usdc")
        subprocess.run(
            [sys.executable, "-m", "blendsynth", "synth", "--target", target, "--training", *training, "--output", farm, "--quiet"],
            check=True,
        )
        same = open(farm, "rb").read() == watched
    return dict(quick=quick, exact=exact, same=same, inside=inside)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    print(
        f"watch, save -> file ({time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores; best / median of "
        f"{2 * args.repeats} saves per kind)"
    )
    for name, cfg in CASES.items():
        r = run_case(name, cfg, args.repeats)
        for kind in ("local", "broad"):
            q, e = np.array(r["quick"][kind]), np.array(r["exact"][kind])
            print(
                f"  {name:12s} {kind:5s} edit: quick on disk {q.min():.2f} / {np.median(q):.2f} s, "
                f"exact on disk {e.min():.2f} / {np.median(e):.2f} s"
            )
        print(
            f"  {name:12s} of which the loop's own work (from noticing the save): quick "
            f"{np.median(r['inside']['quick result']):.2f} s, exact {np.median(r['inside']['exact result']):.2f} s (medians)"
        )
        print(f"  {name:12s} file left after the last save {'==' if r['same'] else '!='} blendsynth synth of that sculpt (bytes)")
    print("  targets (W1): quick <= 0.5 s, exact <= 1.5 s; hidden-size first new file no slower than 0.57-0.60 s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
