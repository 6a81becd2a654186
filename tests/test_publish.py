"""Publishing recipes: real pyblish plugins, the plain hooks over the same steps, and safe integration."""

from __future__ import annotations

import os
import threading

import pyblish.api
import pyblish.util
import pytest

import blendsynth.hosts.pyblish
from blendsynth.hosts import hooks
from blendsynth.job import publish

from test_plugin_and_recipes import write_recipe_stage

GOOD = ("Good", ["/Chars/Ada", "/Chars/Bram"], "./good.usdc")
BROKEN = ("Broken", ["/Chars/Ada", "/Chars/Ghost"], "./broken.usdc")


@pytest.fixture
def registered():
    pyblish.api.deregister_all_plugins()
    pyblish.api.deregister_all_paths()
    blendsynth.hosts.pyblish.register()
    yield
    pyblish.api.deregister_all_plugins()


def run_pyblish(stage_path, **data):
    context = pyblish.api.Context()
    context.data["currentFile"] = str(stage_path)
    context.data.update(data)
    return pyblish.util.publish(context)


def records(context):
    """(plugin class name, instance name or None, success, error text) per result."""
    return [
        (
            r["plugin"].__name__,
            r["instance"].name if r["instance"] is not None else None,
            r["success"],
            str(r["error"]) if r["error"] else None,
        )
        for r in context.data["results"]
    ]


def test_pyblish_publishes_a_good_recipe_through_all_four_plugins(tmp_path, registered):
    recipe = tmp_path / "recipes.usda"
    write_recipe_stage(recipe, [GOOD])
    context = run_pyblish(recipe)
    got = records(context)
    assert [(p, ok) for p, _, ok, _ in got] == [
        ("CollectBlendsynthRecipes", True),
        ("ValidateBlendsynthRecipe", True),
        ("ExtractBlendsynthCharacter", True),
        ("IntegrateBlendsynthCharacter", True),
    ]
    (instance,) = list(context)
    assert instance.data["family"] == "blendsynth.recipe"
    assert instance.data["published"] == str(tmp_path / "good.usdc")
    assert (tmp_path / "good.usdc").exists()
    assert [f for f in os.listdir(tmp_path) if f.startswith(".")] == []


def test_pyblish_stops_after_a_failed_validation_and_extracts_nothing(tmp_path, registered):
    recipe = tmp_path / "recipes.usda"
    write_recipe_stage(recipe, [GOOD, BROKEN])
    context = run_pyblish(recipe)
    got = records(context)
    plugins = [p for p, *_ in got]
    assert "ExtractBlendsynthCharacter" not in plugins and "IntegrateBlendsynthCharacter" not in plugins
    failed = [(inst, err) for p, inst, ok, err in got if not ok]
    assert failed == [
        (
            f"{recipe}:/Broken",
            f"{recipe}:/Broken: training character /Chars/Ghost does not exist on the stage (check the relationship and the references)",
        )
    ]
    assert not (tmp_path / "good.usdc").exists() and not (tmp_path / "broken.usdc").exists()


def test_pyblish_discovers_the_plugins_from_their_folder(tmp_path):
    pyblish.api.deregister_all_plugins()
    pyblish.api.deregister_all_paths()
    pyblish.api.register_plugin_path(blendsynth.hosts.pyblish.PLUGIN_PATH)
    try:
        names = sorted(p.__name__ for p in pyblish.api.discover())
        assert names == sorted(p.__name__ for p in blendsynth.hosts.pyblish.plugin_classes())
        recipe = tmp_path / "recipes.usda"
        write_recipe_stage(recipe, [GOOD])
        context = run_pyblish(recipe)
        assert all(ok for _, _, ok, _ in records(context)) and (tmp_path / "good.usdc").exists()
    finally:
        pyblish.api.deregister_all_paths()


@pytest.mark.parametrize("target", ["recipe", "input", "folder"])
def test_an_output_on_the_recipe_stage_an_input_or_a_folder_is_refused_before_extraction(tmp_path, registered, target):
    recipe = tmp_path / "recipes.usda"
    (tmp_path / "adir.usdc").mkdir()
    output = {
        "recipe": "./recipes.usda",
        "input": os.path.relpath(os.path.join(os.path.dirname(__file__), "..", "sample_stages", "Ada.usdc"), tmp_path),
        "folder": "./adir.usdc",
    }[target]
    write_recipe_stage(recipe, [("Bad", ["/Chars/Ada", "/Chars/Bram"], output)])
    before = recipe.read_bytes()
    # (an input lies outside the recipe's folder: let it out, to see the input check itself)
    got = records(run_pyblish(recipe, blendsynthAllowAnyOutput=target == "input"))
    errors = [err for _, _, ok, err in got if not ok]
    assert len(errors) == 1 and ("is an input or the recipe stage itself" in errors[0] or "is a folder" in errors[0]), errors
    assert recipe.read_bytes() == before
    results = hooks.publish(str(recipe), allow_any_output=target == "input")  # the plain hooks refuse it the same way
    assert [(r.step, r.success) for r in results] == [("collect", True), ("validate", False)]


def test_the_hooks_record_every_step(tmp_path):
    recipe = tmp_path / "recipes.usda"
    write_recipe_stage(recipe, [GOOD, BROKEN])
    results = hooks.publish(str(recipe))
    assert [(r.step, r.instance.rsplit(":", 1)[-1], r.success) for r in results] == [
        ("collect", str(recipe).rsplit(":", 1)[-1], True),
        ("validate", "/Good", True),
        ("extract", "/Good", True),
        ("integrate", "/Good", True),
        ("validate", "/Broken", False),
    ]
    assert (tmp_path / "good.usdc").exists() and not (tmp_path / "broken.usdc").exists()


def test_integration_never_follows_a_planted_link_and_leaves_no_temporary_file(tmp_path):
    victim = tmp_path / "victim.usda"
    victim.write_text("#usda 1.0\n")
    staged = tmp_path / "staged.usdc"
    staged.write_bytes(b"new result")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    # the temporary name of the old code, planted as a link to another file
    os.symlink(victim, out_dir / ".result.usdc.integrating")
    publish.place_file(str(staged), str(out_dir / "result.usdc"))
    assert (out_dir / "result.usdc").read_bytes() == b"new result"
    assert victim.read_text() == "#usda 1.0\n"
    assert sorted(os.listdir(out_dir)) == [".result.usdc.integrating", "result.usdc"]


def test_a_failed_copy_leaves_the_previous_output_and_no_temporary_file(tmp_path, monkeypatch):
    out = tmp_path / "result.usdc"
    out.write_bytes(b"previous")
    staged = tmp_path / "staged.usdc"
    staged.write_bytes(b"new")

    from blendsynth import outputs

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(outputs.os, "fsync", full_disk)  # the disk fills while the copy lands beside its destination
    with pytest.raises(publish.OutputError, match="No space left on device"):
        publish.place_file(str(staged), str(out))
    assert out.read_bytes() == b"previous" and sorted(os.listdir(tmp_path)) == ["result.usdc", "staged.usdc"]


def test_two_concurrent_placements_of_one_output_give_one_whole_file(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_bytes(b"A" * 4_000_000)
    b.write_bytes(b"B" * 4_000_000)
    out = tmp_path / "result.usdc"
    threads = [threading.Thread(target=publish.place_file, args=(str(s), str(out))) for s in (a, b) * 3]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    data = out.read_bytes()
    assert data in (a.read_bytes(), b.read_bytes())
    assert sorted(os.listdir(tmp_path)) == ["a", "b", "result.usdc"]


@pytest.mark.slow
def test_recipe_outputs_stay_inside_their_layers_folder_unless_allowed(tmp_path, registered):
    inside = tmp_path / "shot"
    inside.mkdir()
    recipe = inside / "recipes.usda"
    write_recipe_stage(
        recipe,
        [
            ("Up", ["/Chars/Ada", "/Chars/Bram"], "../escaped.usdc"),
            ("Abs", ["/Chars/Ada", "/Chars/Bram"], str(tmp_path / "abs.usdc")),
            ("Fine", ["/Chars/Ada", "/Chars/Bram"], "./sub/fine.usdc"),
        ],
    )
    os.symlink(tmp_path, inside / "link")
    got = records(run_pyblish(recipe))
    errors = sorted(err for _, _, ok, err in got if not ok)
    assert len(errors) == 2 and all("where this recipe may write; pass --output-root DIR or --allow-any-output" in e for e in errors)
    assert not (tmp_path / "escaped.usdc").exists() and not (tmp_path / "abs.usdc").exists()
    # convert: the same rule, one line per refused recipe, the others still convert
    from usd_helpers import run_cli

    res = run_cli("convert", str(recipe), "--quiet")
    assert res.returncode == 1 and res.stderr.count("where this recipe may write") == 2
    assert (inside / "sub" / "fine.usdc").exists() and not (tmp_path / "escaped.usdc").exists()
    res = run_cli("convert", str(recipe), "--output-root", str(tmp_path), "--quiet")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "escaped.usdc").exists() and (tmp_path / "abs.usdc").exists()


@pytest.mark.slow
def test_a_link_leading_out_of_the_recipes_folder_is_refused(tmp_path):
    from usd_helpers import run_cli

    inside = tmp_path / "shot"
    inside.mkdir()
    (tmp_path / "outside").mkdir()
    os.symlink(tmp_path / "outside", inside / "out")
    recipe = inside / "recipes.usda"
    write_recipe_stage(recipe, [("Linked", ["/Chars/Ada", "/Chars/Bram"], "./out/x.usdc")])
    res = run_cli("convert", str(recipe), "--quiet")
    assert res.returncode == 1 and "is outside" in res.stderr and not (tmp_path / "outside" / "x.usdc").exists()
    assert run_cli("convert", str(recipe), "--allow-any-output", "--quiet").returncode == 0
    assert (tmp_path / "outside" / "x.usdc").exists()


@pytest.mark.slow
def test_two_recipes_with_one_output_both_fail_and_a_folder_output_fails_alone(tmp_path):
    from usd_helpers import run_cli

    recipe = tmp_path / "recipes.usda"
    (tmp_path / "dir.usdc").mkdir()
    write_recipe_stage(
        recipe,
        [
            ("A", ["/Chars/Ada", "/Chars/Bram"], "./same.usdc"),
            ("B", ["/Chars/Ada", "/Chars/Bram"], "./same.usdc"),
            ("D", ["/Chars/Ada", "/Chars/Bram"], "./dir.usdc"),
            ("Ok", ["/Chars/Ada", "/Chars/Bram"], "./ok.usdc"),
        ],
    )
    res = run_cli("convert", str(recipe), "--quiet")
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert sum("is written by 2 recipes" in l for l in lines) == 2 and sum("is a folder" in l for l in lines) == 1, lines
    assert "internal error" not in res.stderr and (tmp_path / "ok.usdc").exists() and not (tmp_path / "same.usdc").exists()


def crowd_stage(tmp_path):
    """Several recipes on one stage and no defaultPrim (a crowd file): a job file, not an asset."""
    from pxr import Usd

    recipe = tmp_path / "crowd.usda"
    write_recipe_stage(recipe, [GOOD, ("Other", ["/Chars/Bram", "/Chars/Ada"], "./other.usdc")])
    stage = Usd.Stage.Open(str(recipe))
    stage.ClearDefaultPrim()
    stage.GetRootLayer().Save()
    return recipe


@pytest.mark.slow
def test_a_crowd_file_without_a_default_prim_validates_inspects_and_publishes(tmp_path, registered):
    from usd_helpers import run_cli

    recipe = crowd_stage(tmp_path)
    v = run_cli("validate", str(recipe))
    assert v.returncode == 0 and v.stdout == f"{recipe}: no problems found\n", (v.stdout, v.stderr)
    i = run_cli("inspect", str(recipe), "--check")
    assert i.returncode == 0, i.stderr
    assert "recipe at /Good" in i.stdout and "recipe at /Other" in i.stdout and f"{recipe}: no problems found" in i.stdout
    assert all(r.success for r in hooks.publish(str(recipe)))
    context = run_pyblish(recipe)
    assert all(ok for _, _, ok, _ in records(context)), records(context)
    assert (tmp_path / "good.usdc").exists() and (tmp_path / "other.usdc").exists()


@pytest.mark.slow
def test_inspect_check_prints_its_findings_as_text(tmp_path):
    from usd_helpers import run_cli

    recipe = tmp_path / "recipes.usda"
    write_recipe_stage(recipe, [GOOD, BROKEN])
    i = run_cli("inspect", str(recipe), "--check")
    assert i.returncode == 1
    assert f"error: {recipe}:/Broken: training character /Chars/Ghost does not exist" in i.stdout
    assert i.stdout.rstrip().endswith(f"{recipe}: 1 error(s), 0 warning(s)")
