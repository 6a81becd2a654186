"""blendsynth batch: recipes as Dask tasks, the same results as convert, shared work done once per worker."""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from blendsynth.hosts import batch
from blendsynth.stage.recipe import training_key

from test_plugin_and_recipes import write_recipe_stage
from usd_helpers import run_cli

CHARS = ["/Chars/Ada", "/Chars/Bram", "/Chars/Third"]


def result_arrays(path):
    stage = Usd.Stage.Open(str(path))
    mesh = next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    get = lambda name: np.asarray(mesh.GetAttribute(name).Get())  # noqa: E731
    shapes = {p.GetName(): np.asarray(p.GetAttribute("offsets").Get()) for p in mesh.GetChildren()}
    return get("points"), get("primvars:blendsynth:weights"), get("primvars:blendsynth:label"), shapes


def assert_same(a, b):
    pa, wa, la, sa = result_arrays(a)
    pb, wb, lb, sb = result_arrays(b)
    assert np.array_equal(pa, pb) and np.array_equal(wa, wb) and np.array_equal(la, lb)
    assert sa.keys() == sb.keys() and all(np.array_equal(sa[k], sb[k]) for k in sa)


@pytest.fixture(scope="module")
def recipes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("batch")
    stages = []
    for s in range(2):  # two recipe stages over the same training assets
        path = folder / f"recipes{s}.usda"
        write_recipe_stage(path, [(f"R{s}{i}", CHARS if i % 2 else CHARS[:2], f"./out{s}{i}.usdc") for i in range(3)])
        stages.append(path)
    return folder, stages


@pytest.mark.slow
def test_batch_gives_what_convert_gives_and_reuses_the_training_set(recipes, tmp_path):
    folder, stages = recipes
    report = tmp_path / "batch.json"
    res = run_cli("batch", *map(str, stages), "--workers", "2", "--report", str(report))
    assert res.returncode == 0, res.stderr
    lines = [l for l in res.stderr.splitlines() if "] " in l]
    assert len(lines) == 6 and all(l.startswith("blendsynth: [") for l in lines), res.stderr
    rep = json.loads(report.read_text())
    recs = rep["recipes"]
    assert sorted(r["recipe"] for r in recs) == sorted(f"{p}:/R{s}{i}" for s, p in enumerate(stages) for i in range(3))
    assert all(r["outcome"] == "ok" and r["seconds"] > 0 and r["worker"].startswith("tcp://127.0.0.1:") for r in recs)
    assert any(r["cached_training"] for r in recs)  # 6 recipes, 2 training sets, 2 workers: some reuse
    assert len(rep["workers"]) == 2 and all(w["peak_rss_mb"] > 0 for w in rep["workers"].values())
    # each recipe converted alone gives the same points, weights, labels and shapes, to the last bit
    for s, stage in enumerate(stages):
        copy = tmp_path / f"conv{s}"
        copy.mkdir()
        text = stage.read_text().replace("@./out", f"@{copy}/out")
        moved = folder / f"conv_{s}.usda"
        moved.write_text(text)
        assert run_cli("convert", str(moved), "--allow-any-output", "--quiet").returncode == 0  # outputs elsewhere on purpose
        for i in range(3):
            assert_same(folder / f"out{s}{i}.usdc", copy / f"out{s}{i}.usdc")


@pytest.mark.slow
def test_a_failing_recipe_is_retried_then_reported_while_the_others_finish(tmp_path):
    stage = tmp_path / "r.usda"
    write_recipe_stage(
        stage,
        [
            ("Good", CHARS[:2], "./good.usdc"),
            ("Ghost", ["/Chars/Ada", "/Chars/Nobody"], "./ghost.usdc"),
            ("Twin1", CHARS[:2], "./twin.usdc"),
            ("Twin2", CHARS[:2], "./twin.usdc"),
        ],
    )
    report = tmp_path / "rep.json"
    res = run_cli("batch", str(stage), "--workers", "1", "--retries", "2", "--report", str(report))
    assert res.returncode == 1
    errors = [l for l in res.stderr.splitlines() if "error:" in l]
    assert any(f"{stage}:/Ghost: training character /Chars/Nobody does not exist on the stage" in l for l in errors), res.stderr
    assert any("twin.usdc: written by 2 recipes" in l for l in errors), res.stderr
    assert "Traceback" not in res.stderr and "Compute Failed" not in res.stderr
    recs = {r["recipe"]: r for r in json.loads(report.read_text())["recipes"]}
    assert recs[f"{stage}:/Good"]["outcome"] == "ok"
    assert recs[f"{stage}:/Ghost"]["outcome"] == "failed" and recs[f"{stage}:/Ghost"]["output"] == str(tmp_path / "ghost.usdc")
    assert sorted(os.listdir(tmp_path)) == ["good.usdc", "r.usda", "rep.json"]  # nothing partial, no temporary file


@pytest.mark.slow
def test_submit_puts_recipes_on_a_pipelines_own_client(recipes):
    from distributed import Client, LocalCluster

    folder, stages = recipes
    # in-process: no network at all
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, Client(cluster) as client:
        assert client.scheduler.address.startswith("inproc://")
        futures = batch.submit(client, [str(stages[0])])
        records = client.gather(futures)
    assert [r.outcome for r in records] == ["ok"] * 3
    assert [r.cached_training for r in records].count(True) >= 1


def test_the_training_key_follows_the_assets_and_the_recipe_stages_own_opinions(tmp_path):
    from blendsynth.stage.files import open_stage
    from blendsynth.stage.recipe import find_recipes, read_recipe, recipe_characters

    stage_path = tmp_path / "r.usda"
    write_recipe_stage(stage_path, [("A", CHARS, "./a.usdc"), ("B", CHARS, "./b.usdc"), ("C", CHARS[:2], "./c.usdc")])

    def keys(path):
        stage = open_stage(str(path))
        out = []
        for prim in find_recipes(stage):
            recipe = read_recipe(stage, prim, str(path))
            tgt, _ = recipe_characters(stage, str(path), recipe)
            out.append(training_key(stage, recipe, tgt, None))
        return out

    a, b, c = keys(stage_path)
    assert a == b and a != c
    # another variant selected on the recipe stage is another training set
    text = stage_path.read_text()
    assert 'who = "Esme"' in text
    stage_path.write_text(text.replace('who = "Esme"', 'who = "Cleo"'))
    assert keys(stage_path)[0] != a


@pytest.mark.slow
def test_batch_sends_the_tasks_to_a_running_scheduler(recipes, tmp_path):
    from distributed import LocalCluster

    folder, stages = recipes
    stage = tmp_path / "r.usda"
    write_recipe_stage(stage, [("Solo", CHARS[:2], "./solo.usdc")])
    with LocalCluster(n_workers=1, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as cluster:
        res = run_cli("batch", str(stage), "--scheduler", cluster.scheduler_address, "--report", str(tmp_path / "r.json"))
        assert res.returncode == 0, res.stderr
        workers = set(cluster.scheduler_info["workers"])
    rec = json.loads((tmp_path / "r.json").read_text())["recipes"][0]
    assert rec["outcome"] == "ok" and rec["worker"] in workers and (tmp_path / "solo.usdc").exists()


def test_a_changed_asset_is_another_training_set(tmp_path):
    import shutil

    from pxr import Sdf

    from blendsynth.stage.files import open_stage
    from blendsynth.stage.recipe import find_recipes, read_recipe, recipe_characters
    from usd_helpers import SAMPLES

    for n in ("Ada", "Bram", "sculpt"):
        shutil.copy(os.path.join(SAMPLES, f"{n}.usdc"), tmp_path)
    path = tmp_path / "r.usda"
    layer = Sdf.Layer.CreateNew(str(path))
    stage = Usd.Stage.Open(layer)
    prim = stage.DefinePrim("/Sculpt")
    prim.GetReferences().AddReference("./sculpt.usdc", "/Sculpt")
    for n in ("Ada", "Bram"):
        stage.DefinePrim(f"/T/{n}").GetReferences().AddReference(f"./{n}.usdc", f"/{n}")
    prim.ApplyAPI("BlendsynthRecipeAPI")
    prim.CreateRelationship("blendsynth:recipe:training").SetTargets(["/T/Ada", "/T/Bram"])
    prim.GetAttribute("blendsynth:recipe:output").Set(Sdf.AssetPath("./o.usdc"))
    layer.Save()
    del stage

    def key():
        st = open_stage(str(path))
        recipe = read_recipe(st, find_recipes(st)[0], str(path))
        return training_key(st, recipe, recipe_characters(st, str(path), recipe)[0], None)

    before = key()
    assert key() == before
    later = time.time() + 5
    os.utime(tmp_path / "Bram.usdc", (later, later))
    assert key() != before


@pytest.mark.slow
def test_a_worker_picks_up_an_asset_changed_on_disk(tmp_path):
    """The cached training set keeps its layers open in the worker; a changed file must still be read anew."""
    stage_path = tmp_path / "r.usda"
    write_recipe_stage(stage_path, [("A", CHARS[:2], "./a.usdc")])
    tasks, failures = batch.collect_tasks([str(stage_path)])
    assert not failures
    batch._CACHE.clear()
    first = batch.convert_one(tasks[0])
    assert not first.cached_training and batch.convert_one(tasks[0]).cached_training
    # the recipe stage now selects another character for /Chars/Third and uses it
    text = stage_path.read_text().replace("/Chars/Bram>", "/Chars/Third>")
    stage_path.write_text(text)
    later = time.time() + 5
    os.utime(stage_path, (later, later))
    again = batch.convert_one(batch.collect_tasks([str(stage_path)])[0][0])
    assert not again.cached_training and again.report.characters[1] == "Third"
    batch._CACHE.clear()


@pytest.mark.slow
def test_a_batch_report_over_a_recipe_stage_is_refused_before_any_task(tmp_path):
    stage = tmp_path / "r.usda"
    write_recipe_stage(stage, [("A", CHARS[:2], "./a.usdc")])
    before = stage.read_bytes()
    for target, words in ((stage, "would overwrite an input stage"), (tmp_path / "a.usdc", "would overwrite a recipe's output")):
        res = run_cli("batch", str(stage), "--workers", "1", "--report", str(target), "--quiet")
        assert res.returncode == 1 and words in res.stderr, res.stderr
    assert stage.read_bytes() == before and not (tmp_path / "a.usdc").exists()


def test_batch_confines_recipe_outputs_like_convert(tmp_path):
    inside = tmp_path / "shot"
    inside.mkdir()
    stage = inside / "r.usda"
    write_recipe_stage(stage, [("Out", CHARS[:2], "../out.usdc"), ("In", CHARS[:2], "./in.usdc")])
    tasks, failures = batch.collect_tasks([str(stage)])
    assert [t.prim_path for t in tasks] == ["/In"]
    assert (
        len(failures) == 1 and "/Out: blendsynth:recipe:output" in failures[0] and "--output-root DIR or --allow-any-output" in failures[0]
    )
    tasks, failures = batch.collect_tasks([str(stage)], output_root=str(tmp_path))
    assert not failures and len(tasks) == 2


def test_a_batch_record_keeps_the_report_keys_of_a_written_and_of_a_failed_recipe_and_crosses_dask_whole():
    import pickle

    ok = batch.BatchRecord(recipe="r.usda:/A", output="/o/a.usdc", outcome="ok", seconds=2.5, worker="tcp://w", warnings=("w1",))
    assert ok.to_json() == {
        "recipe": "r.usda:/A",
        "output": "/o/a.usdc",
        "outcome": "ok",
        "seconds": 2.5,
        "worker": "tcp://w",
        "cached_training": False,
        "warnings": ["w1"],
        "notes": [],
    }
    failed = batch.records.failure("r.usda:/B: no such character", "r.usda:/B", "/o/b.usdc", None, None)
    assert list(failed.to_json()) == ["recipe", "output", "outcome", "reason", "seconds", "worker"] and not failed.ok
    err = pickle.loads(pickle.dumps(batch.RecipeFailed(failed)))  # as a worker's exception reaches the client
    assert err.record == failed and str(err) == "r.usda:/B: no such character"
    result = batch.BatchResult([ok, failed], {"tcp://w": batch.WorkerStats(peak_rss_mb=12.0)}, None)
    assert result.failed == [failed]
    assert json.loads(json.dumps(result.to_json())) == {
        "recipes": [ok.to_json(), failed.to_json()],
        "workers": {"tcp://w": {"peak_rss_mb": 12.0}},
        "dashboard": None,
    }
