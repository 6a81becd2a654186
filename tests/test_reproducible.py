"""The same inputs and options give byte-identical files, so pipelines can cache and version results by content."""

from __future__ import annotations

import os

import pytest

from usd_helpers import SAMPLES, run_cli

SCULPT = os.path.join(SAMPLES, "sculpt.usdc")
TRAINING = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Cleo")]


@pytest.mark.kernels
@pytest.mark.slow
@pytest.mark.parametrize("ext", ["usdc", "usda"])
def test_two_runs_of_one_job_write_the_same_bytes(tmp_path, ext):
    """... whatever the number of threads (the second run synthesizes three shapes at once)."""
    outs = []
    for run, threads in (("a", "1"), ("b", "3")):
        folder = tmp_path / run
        folder.mkdir()
        out = folder / f"New.{ext}"
        res = run_cli(
            "synth",
            "--target",
            SCULPT,
            "--training",
            *TRAINING,
            "--output",
            str(out),
            "--overlay",
            str(folder / "over.usda"),
            "--save-recipe",
            str(folder / "recipe.usda"),
            "--report",
            str(folder / "r.json"),
            "--quiet",
            "--threads",
            threads,
            cwd=str(tmp_path),
        )
        assert res.returncode == 0, res.stderr
        outs.append(folder)
    for name in (f"New.{ext}", "over.usda", "recipe.usda"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
    # timings live in the report only
    import json

    assert json.loads((outs[0] / "r.json").read_text())["timings"]["total"] > 0
    assert b"timings" not in (outs[0] / "over.usda").read_bytes()


@pytest.mark.slow  # a command in a subprocess (its start-up is most of it)
def test_a_thread_count_below_one_is_bad_usage(tmp_path):
    res = run_cli(
        "synth", "--target", SCULPT, "--training", *TRAINING, "--output", str(tmp_path / "N.usdc"), "--threads", "0", cwd=str(tmp_path)
    )
    assert res.returncode == 2
    assert "--threads: must be a whole number from 1 to 256, got 0" in res.stderr
    assert not (tmp_path / "N.usdc").exists()
