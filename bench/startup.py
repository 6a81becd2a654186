"""Start-up cost of the command: what a job imports before its work (the command line and the job,
which import pxr) against importing pxr, numpy and scipy alone; and ``blendsynth --version``, which
imports no pxr (so it starts below that floor).

Whole processes, interleaved and repeated (median of N), so the machine's noise hits them alike.
Target (issue 11): blendsynth's own imports add at most 0.2 s; optional extras (pyblish, the picture
modules, dask, watchfiles) are imported only when used.

    python bench/startup.py [N]
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

FLOOR = "import pxr.Usd, pxr.UsdGeom, pxr.UsdSkel, pxr.Sdf, numpy, scipy.sparse, scipy.sparse.linalg"
# the picture modules (blendsynth.images' maps and previews: OpenImageIO), not the package: its
# images.textures (numpy only) is imported by the options; dask and watchfiles: batch and watch
EXTRAS = ("pyblish", "OpenImageIO", "blendsynth.images.maps", "blendsynth.images.preview", "blendsynth.hosts.pyblish", "dask", "watchfiles")
JOB = "import blendsynth.cli, blendsynth.job.run"  # what `blendsynth synth` imports before reading a stage
PROBE = f"import sys; import blendsynth.cli; print(' '.join(m for m in {EXTRAS!r} if m in sys.modules))"


def wall(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t


def main(n: int = 7) -> None:
    floor, job, version = [], [], []
    for _ in range(n):
        floor.append(wall([sys.executable, "-c", FLOOR]))
        job.append(wall([sys.executable, "-c", JOB]))
        version.append(wall([sys.executable, "-m", "blendsynth", "--version"]))
    f, j, v = statistics.median(floor), statistics.median(job), statistics.median(version)
    loaded = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, check=True).stdout.split()
    print(f"median of {n} runs each: import pxr+numpy+scipy {f:.3f} s; a job's imports {j:.3f} s; blendsynth --version {v:.3f} s")
    print(f"blendsynth's own start-up: {j - f:+.3f} s (target <= 0.2 s), ratio {j / f:.2f}x; --version (no pxr) {v / f:.2f}x of the floor")
    print(f"optional modules loaded by the command line at start-up: {', '.join(loaded) or 'none'}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 7)
