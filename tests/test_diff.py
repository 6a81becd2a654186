"""`blendsynth diff A B`: what moved between two results, and an exit code a pipeline can gate on."""

from __future__ import annotations

import json
import os

import pytest

from usd_helpers import SAMPLES, run_cli

pytestmark = pytest.mark.slow  # every test here takes seconds: left out of the fast suite (`-m "not slow"`)

SCULPT = os.path.join(SAMPLES, "sculpt.usdc")
CHARS = {n: os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Cleo", "Dov")}


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    folder = tmp_path_factory.mktemp("diff")
    out = {}
    for label, names in (("abc", ("Ada", "Bram", "Cleo")), ("abd", ("Ada", "Bram", "Dov"))):
        path = folder / label / "New.usdc"
        res = run_cli("synth", "--target", SCULPT, "--training", *(CHARS[n] for n in names), "--output", str(path), "--quiet")
        assert res.returncode == 0, res.stderr
        out[label] = str(path)
    return out


def test_a_result_against_the_same_job_is_no_difference(results, tmp_path):
    again = tmp_path / "New.usdc"
    res = run_cli("synth", "--target", SCULPT, "--training", CHARS["Ada"], CHARS["Bram"], CHARS["Cleo"], "--output", str(again), "--quiet")
    assert res.returncode == 0
    d = run_cli("diff", results["abc"], str(again))
    assert d.returncode == 0, d.stdout + d.stderr
    assert "no difference beyond the tolerances" in d.stdout and "neutral: RMS 0, largest 0" in d.stdout


def test_two_results_of_other_characters_differ_per_character_and_per_expression(results):
    d = run_cli("diff", results["abc"], results["abd"])
    assert d.returncode == 1
    assert "weight of Cleo: -" in d.stdout and "weight of Dov: +" in d.stdout and "jawOpen: RMS" in d.stdout
    j = json.loads(run_cli("diff", results["abc"], results["abd"], "--json").stdout)
    assert j["differ"] and j["weights"]["Dov"]["largest"] > 0 > j["weights"]["Cleo"]["largest"]
    assert set(j["expressions"]) >= {"jawOpen", "jawOpen/half", "eyeBlink_L"} and j["neutral"]["largest"] > 0
    loose = run_cli("diff", results["abc"], results["abd"], "--tolerance", "1e6", "--weight-tolerance", "1")
    assert loose.returncode == 0, loose.stdout  # within a tolerance that large, nothing differs


def test_diff_of_two_topologies_is_one_line(results):
    d = run_cli("diff", results["abc"], os.path.join(SAMPLES, "bad", "mismatched_topology.usdc"))
    assert d.returncode == 1 and d.stderr.count("\n") == 1 and "diff compares characters on one topology" in d.stderr
