"""The whole W1 command of two checkouts, interleaved in one run (median of N pairs).

    python bench/compare_e2e.py OTHER_SRC [N]

OTHER_SRC is another checkout's ``src`` folder (e.g. a ``git worktree`` of an
earlier commit); this checkout's installed package is the other side. Both run
``blendsynth synth`` on the same W1 stages (bench/e2e.py builds them), .usdc in
and out, as whole processes, alternately, so the machine's noise hits both.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time

from core import WORKLOADS  # noqa: E402
from e2e import build  # noqa: E402


def run(env, target, training, out) -> float:
    t = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "blendsynth", "synth", "--target", target, "--training", *training, "--output", out, "--quiet"],
        check=True,
        env=env,
    )
    return time.perf_counter() - t


def main(argv) -> int:
    other, n = argv[0], int(argv[1]) if len(argv) > 1 else 5
    with tempfile.TemporaryDirectory() as folder:
        target, training = build(folder, WORKLOADS["W1"])
        ours_env = dict(os.environ)
        theirs_env = dict(os.environ, PYTHONPATH=other)
        ours, theirs = [], []
        for i in range(n):
            theirs.append(run(theirs_env, target, training, os.path.join(folder, f"theirs{i}.usdc")))
            ours.append(run(ours_env, target, training, os.path.join(folder, f"ours{i}.usdc")))
        a, b = statistics.median(ours), statistics.median(theirs)
        print(f"W1 synth, median of {n} interleaved pairs: this checkout {a:.2f} s, {other} {b:.2f} s, ratio {a / b:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
