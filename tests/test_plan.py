"""`blendsynth synth --plan`: the job as it would run, checked as it would be, and nothing written."""

from __future__ import annotations

import pytest
import json
import os

from usd_helpers import SAMPLES, run_cli

SCULPT = os.path.join(SAMPLES, "sculpt.usdc")
TRAINING = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Dov")]


@pytest.mark.slow
def test_a_plan_names_characters_expressions_outputs_and_memory_and_writes_nothing(tmp_path):
    args = [
        "synth",
        "--target",
        SCULPT,
        "--training",
        *TRAINING,
        "--output",
        str(tmp_path / "out" / "New.usdc"),
        "--report",
        str(tmp_path / "r.json"),
        "--plan",
    ]
    res = run_cli(*args)
    assert res.returncode == 0, res.stderr
    assert "character Dov: " in res.stdout and "expression jawOpen (from all); inbetweens half (from Ada, Bram)" in res.stdout
    assert f"writes {tmp_path / 'out' / 'New.usdc'}" in res.stdout and "(fits)" in res.stdout
    plan = json.loads(run_cli(*args, "--json").stdout)
    assert [c["name"] for c in plan["characters"]] == ["Ada", "Bram", "Dov"] and plan["fits"]
    assert plan["points"] == 9409 and {e["name"] for e in plan["expressions"]} >= {"jawOpen", "eyeBlink_L"}
    assert plan["memory_estimate"] > 1e8
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_plan_checks_the_outputs_as_the_job_would(tmp_path):
    res = run_cli("synth", "--target", SCULPT, "--training", *TRAINING, "--output", TRAINING[0], "--plan")
    assert res.returncode == 1 and res.stderr.count("\n") == 1 and "would overwrite an input stage" in res.stderr


def _recipes(tmp_path):
    from test_plugin_and_recipes import write_recipe_stage

    stage = tmp_path / "recipes.usda"
    chars = ["/Chars/Ada", "/Chars/Bram", "/Chars/Third"]
    write_recipe_stage(
        stage,
        [
            ("First", chars[:2], "./first.usdc"),
            ("Second", chars, "./second.usdc"),
            ("Ghost", ["/Chars/Ada", "/Chars/Nobody"], "./ghost.usdc"),
        ],
    )
    return stage


@pytest.mark.slow
def test_convert_and_batch_plan_every_recipe_name_the_ones_that_would_fail_and_write_nothing(tmp_path):
    stage = _recipes(tmp_path)
    before = sorted(os.listdir(tmp_path))
    for sub in (["convert", str(stage)], ["batch", str(stage), "--workers", "2"]):
        res = run_cli(*sub, "--plan")
        assert res.returncode == 1, res.stderr  # the Ghost recipe would fail, as the run would say
        assert "plan for " in res.stdout and ":/First: " in res.stdout and ":/Second: " in res.stdout
        assert f"writes {tmp_path / 'first.usdc'}" in res.stdout and "time: about" in res.stdout
        assert "nothing written (--plan)" in res.stdout
        errors = res.stderr.strip().splitlines()
        assert len(errors) == 1 and "/Ghost" in errors[0] and errors[0].startswith("blendsynth: error: ")
        plan = json.loads(run_cli(*sub, "--plan", "--json").stdout)
        assert [p["target"].rsplit(":", 1)[1] for p in plan["recipes"]] == ["/First", "/Second"]
        assert len(plan["failures"]) == 1 and all(p["time_estimate"] > 0 for p in plan["recipes"])
        assert sorted(os.listdir(tmp_path)) == before


def test_the_time_estimate_grows_with_the_job():
    from blendsynth.job import time_estimate
    from blendsynth.images.textures import TextureCost

    base = time_estimate(12_000, 10, 6, 0.3)
    assert time_estimate(24_000, 10, 6, 0.3) > base and time_estimate(12_000, 50, 6, 0.3) > base
    assert time_estimate(12_000, 10, 60, 0.3) > base and time_estimate(12_000, 10, 6, 1.0) > base
    assert time_estimate(12_000, 15, 6, 0.3) > time_estimate(12_000, 14, 6, 0.3)  # 455 candidate sets against 364
    assert time_estimate(12_000, 10, 0) > 0.5  # a process starting and loading USD is never free
    skins = TextureCost(read=4096**2 * 5 * 3, blend=4096**2 * 5 * 3)
    assert time_estimate(12_000, 10, textures=skins) > base + 1.0  # the skin textures are counted


def test_the_plan_says_the_pruned_search_runs_its_rounds_where_they_run():
    from types import SimpleNamespace

    from blendsynth.compose.labelling.cost import pool_cost
    from blendsynth.geometry.candidates import POOL_ROUNDS
    from blendsynth.job import search_size
    from blendsynth.job.plan_summary import _candidate_sets
    from blendsynth.options import SynthOptions

    def words(k, **kw):
        search = search_size(12_000, SynthOptions(**kw), k)
        return _candidate_sets(SimpleNamespace(memory=SimpleNamespace(search=search)), k), pool_cost(k, 2000, pruned=search.pruned)

    said, pool = words(40)
    assert said.startswith("9,880 sets of 3, pruned to the sets of each sample's 8 best characters")
    assert said.endswith(f", then up to {POOL_ROUNDS} rounds in which neighbouring regions share their sets") and pool.rounds > 0
    said, pool = words(8, label_search="pruned")  # every list holds every set: no rounds, as the time model says
    assert said == "56 sets of 3, pruned to the sets of each sample's 8 best characters" and pool.rounds == 0
    assert words(40, label_search="exhaustive")[0] == "9,880 sets of 3, all weighed"


def test_the_time_estimate_prices_the_rounds_with_the_frame_terms_the_options_leave_on():
    import math

    from blendsynth.job import search_size, time_estimate
    from blendsynth.options import SynthOptions

    def seconds(k, **kw):
        return time_estimate(12_000, k, 6, 0.3, search=search_size(12_000, SynthOptions(**kw), k))

    both, no_transitions = seconds(50), seconds(50, transition_cost=math.inf)
    neither = seconds(50, transition_cost=math.inf, compare_positions_above=math.inf)
    assert both < no_transitions < neither  # without the frame's terms the labelling has more boundaries to weigh
    assert seconds(50, descriptor="uniform") > both  # the position term needs the edges descriptor
    assert seconds(20) == seconds(20, transition_cost=math.inf)  # the exhaustive search has no rounds


def test_the_time_estimate_prices_the_pruned_search_on_the_numpy_path_where_no_kernel_is_built(monkeypatch):
    from blendsynth.geometry import kernels
    from blendsynth.job import search_size, time_estimate
    from blendsynth.options import SynthOptions

    def seconds(k):
        return time_estimate(12_000, k, 6, 0.3, search=search_size(12_000, SynthOptions(), k))

    compiled = {k: seconds(k) for k in (10, 50, 200)}
    monkeypatch.setattr(kernels, "ENABLED", False)
    numpy_path = {k: seconds(k) for k in (10, 50, 200)}
    # without the kernels the pruned rounds took 8-13x as long (K = 50-200): several seconds more
    assert numpy_path[50] > compiled[50] + 5.0 and numpy_path[200] > compiled[200] + 5.0
    assert numpy_path[10] - compiled[10] < 1.0  # the exhaustive search at K = 10 has no rounds


def test_the_estimates_count_what_the_label_search_holds_and_tries():
    from blendsynth.options import SynthOptions
    from blendsynth.job import memory_estimate, search_size, time_estimate

    def search(k, **kw):
        return search_size(12_000, SynthOptions(**kw), k)

    # the exhaustive search's unaries and messages grow with its sets: K = 60 weighs 34,220 of them
    exhaustive = search(60, label_search="exhaustive")
    assert not exhaustive.pruned and exhaustive.labels == 34_220
    assert memory_estimate(12_000, 60, search=exhaustive) > 3e9 > 3 * memory_estimate(12_000, 60, search=search(60))
    # --set-size 1 at K = 120 weighs 120 sets, exhaustively, over every sample's (120, 120) Gram matrix
    single = search(120, set_size=1)
    assert not single.pruned and single.labels == 120
    assert memory_estimate(12_000, 120, search=single) > memory_estimate(12_000, 120, search=search(120)) + 0.4e9
    assert time_estimate(12_000, 120, search=single) > time_estimate(12_000, 120, search=search(120)) + 5.0
    # a larger set is fitted over more faces of its simplex
    assert search(10, set_size=4).faces == 15
    assert time_estimate(12_000, 10, search=search(10, set_size=4)) > 2 * time_estimate(12_000, 10)
