"""`blendsynth synth --plan`: the job as it would run, checked as it would be, and nothing written."""

from __future__ import annotations

import json
import os

from usd_helpers import SAMPLES, run_cli

SCULPT = os.path.join(SAMPLES, "sculpt.usdc")
TRAINING = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Dov")]


def test_a_plan_names_characters_expressions_outputs_and_memory_and_writes_nothing(tmp_path):
    args = ["synth", "--target", SCULPT, "--training", *TRAINING, "--output", str(tmp_path / "out" / "New.usdc"),
            "--report", str(tmp_path / "r.json"), "--plan"]
    res = run_cli(*args)
    assert res.returncode == 0, res.stderr
    assert "character Dov: " in res.stdout and "expression jawOpen (from all); inbetweens half" in res.stdout
    assert f"writes {tmp_path / 'out' / 'New.usdc'}" in res.stdout and "(fits)" in res.stdout
    plan = json.loads(run_cli(*args, "--json").stdout)
    assert [c["name"] for c in plan["characters"]] == ["Ada", "Bram", "Dov"] and plan["fits"]
    assert plan["points"] == 9409 and {e["name"] for e in plan["expressions"]} >= {"jawOpen", "eyeBlink_L"}
    assert plan["memory_estimate"] > 1e8
    assert list(tmp_path.iterdir()) == []


def test_a_plan_checks_the_outputs_as_the_job_would(tmp_path):
    res = run_cli("synth", "--target", SCULPT, "--training", *TRAINING, "--output", TRAINING[0], "--plan")
    assert res.returncode == 1 and res.stderr.count("\n") == 1 and "would overwrite an input stage" in res.stderr
