"""The benchmarks run: a script under bench/ that prints the figures docs/benchmarks.md quotes
must not break when the records it reads change (bench/libraries.py's grid rows raised a
TypeError once the report's pool became a record). Each test runs one script's smallest case in
a subprocess, as a developer does."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def bench(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "bench" / argv[0]), *argv[1:]], capture_output=True, text=True, cwd=ROOT)


@pytest.mark.slow
def test_the_libraries_benchmark_prints_both_searches_and_the_pools_figures_in_both_kinds_of_row():
    done = bench("libraries.py", "--sizes", "12", "--libraries", "faces", "--grid-sizes", "12", "--grid-libraries", "faces")
    assert done.returncode == 0, done.stderr[-2000:]
    rows = [line for line in done.stdout.splitlines() if line.strip().startswith("K= 12")]
    assert len(rows) == 6  # patchwork, mixed, the grid's library: exhaustive and pruned each
    for exhaustive, pruned in zip(rows[::2], rows[1::2]):
        assert "exhaustive" in exhaustive and "(1.0000x)" in exhaustive and exhaustive.endswith("pool -")
        assert "pruned" in pruned and re.search(r"pool \d+ rounds, 64 sets, \d+ samples, \d+ fits, [\d.]+ s$", pruned), pruned
