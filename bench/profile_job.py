"""A cProfile of one `blendsynth synth` of bench/scaling.py's K grid, in this process (issue 39).

    python bench/profile_job.py LIBRARY K [--rows 40]     # LIBRARY: faces, featured, ict, anny

The job is the grid's (12k points, 6 expressions, the cached fixture of bench/.cache); prints the
profile by cumulative time, then the report's pool counts (rounds, pairs weighed, fits) and the
steps' seconds. CPU-time profile (``time.process_time``), so a loaded machine skews it less than
the wall; compare runs side by side.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import tempfile
import time

import scaling


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("library", choices=scaling.LIBRARIES)
    ap.add_argument("characters", type=int)
    ap.add_argument("--rows", type=int, default=40, help="profile rows to print (default 40)")
    args = ap.parse_args(argv)
    target, training, _ = scaling.cached_build(scaling.GRIDS["12k"], args.characters, 6, False, False, 0, args.library)
    from blendsynth.cli import main as cli

    with tempfile.TemporaryDirectory() as out:
        report = os.path.join(out, "report.json")
        profile = cProfile.Profile(time.process_time)
        profile.enable()
        rc = cli(["synth", "--target", target, "--training", *training, "--output", os.path.join(out, "New.usdc"), "--report", report])
        profile.disable()
        pstats.Stats(profile).sort_stats("cumulative").print_stats(args.rows)
        if rc == 0:
            done = json.load(open(report))
            print("pool:", json.dumps(done["solver"].get("pool")))
            print("steps:", json.dumps({k: round(v, 3) for k, v in done["timings"].items()}))
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
