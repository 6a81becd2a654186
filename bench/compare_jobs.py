"""Whole `blendsynth synth` jobs of bench/scaling.py's grid two ways, interleaved in one run (medians of N pairs).

    python bench/compare_jobs.py --other OTHER_SRC [-n 3] LIBRARY:K [LIBRARY:K ...]
    python bench/compare_jobs.py --searches [-n 3] LIBRARY:K [LIBRARY:K ...]

``--other``: this checkout against another checkout's ``src`` folder (a ``git worktree`` of an
earlier commit, its compiled kernels copied in), the same job, as whole processes with each side's
``PYTHONPATH``; ``--searches``: this checkout, ``--label-search pruned`` against ``exhaustive``.
LIBRARY is one of bench/scaling.py's (faces, featured, ict, anny), K its characters (12k points,
6 expressions, the cached stages of bench/.cache). The two sides alternate, so the machine's load
swings hit both (this machine's swing 3-5x within an hour: compare sides, not runs). Per job: the
wall, compose and the pool's rounds (the report's), the rounds' share of compose, the plan's time
over the wall and the labelling energy of each side.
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

import scaling


def run(target: str, training: list[str], folder: str, env: dict, flags: list[str]) -> dict:
    """One job: its wall and the report's compose, rounds' seconds, plan and energy."""
    report = os.path.join(folder, "report.json")
    t = time.perf_counter()
    subprocess.run(
        scaling.synth_command(target, training, os.path.join(folder, "New.usdc"), "--report", report, "--quiet", *flags),
        check=True,
        env=env,
    )
    wall = time.perf_counter() - t
    rep = json.load(open(report))
    pool = rep["solver"].get("pool") or {}
    return dict(
        wall=wall,
        compose=rep["timings"]["compose"],
        pool=pool.get("seconds", 0.0),
        plan=rep["time_estimate"],
        energy=rep["solver"]["bp_energy"],
    )


def sides(args) -> list[tuple[str, dict, list[str]]]:
    """(name, environment, flags) of each side."""
    if args.other:
        return [("this", dict(os.environ), []), ("other", dict(os.environ, PYTHONPATH=args.other), [])]
    return [(s, dict(os.environ), ["--label-search", s]) for s in ("pruned", "exhaustive")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    how = ap.add_mutually_exclusive_group(required=True)
    how.add_argument("--other", metavar="OTHER_SRC", help="another checkout's src folder: this checkout against it")
    how.add_argument("--searches", action="store_true", help="the pruned label search against the exhaustive one")
    ap.add_argument("-n", type=int, default=3, help="pairs of runs per job (default 3)")
    ap.add_argument("jobs", nargs="+", metavar="LIBRARY:K")
    args = ap.parse_args(argv)
    for job in args.jobs:
        library, k = job.split(":")
        if library not in scaling.LIBRARIES:
            ap.error(f"{library}: not one of {', '.join(scaling.LIBRARIES)}")
        target, training, _ = scaling.cached_build(scaling.GRIDS["12k"], int(k), 6, False, False, 0, library)
        runs: dict[str, list[dict]] = {name: [] for name, _, _ in sides(args)}
        for _ in range(args.n):
            for name, env, flags in sides(args):
                with tempfile.TemporaryDirectory() as folder:
                    runs[name].append(run(target, training, folder, env, flags))
        med = {name: {f: statistics.median(r[f] for r in rs) for f in ("wall", "compose", "pool", "plan")} for name, rs in runs.items()}
        (a, ma), (b, mb) = med.items()
        share = lambda m: m["pool"] / m["compose"] if m["compose"] else 0.0  # noqa: E731
        print(
            f"{library} K={k} ({a} / {b}, median of {args.n}): wall {ma['wall']:.2f} / {mb['wall']:.2f} s ({ma['wall'] / mb['wall']:.2f}x), "
            f"compose {ma['compose']:.2f} / {mb['compose']:.2f} s ({ma['compose'] / mb['compose']:.2f}x), "
            f"rounds {ma['pool']:.2f} / {mb['pool']:.2f} s (share {share(ma):.2f} / {share(mb):.2f}), "
            f"plan / wall {ma['plan'] / ma['wall']:.2f}x / {mb['plan'] / mb['wall']:.2f}x, "
            f"energy {runs[a][0]['energy']:.4f} / {runs[b][0]['energy']:.4f} ({runs[a][0]['energy'] / runs[b][0]['energy']:.4f}x), "
            f"load {os.getloadavg()[0]:.1f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
