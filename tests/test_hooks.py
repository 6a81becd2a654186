"""Pipeline hooks: a failing step is a record, and nothing is extracted after a failed validation."""

import os

from blendsynth import hooks

from test_plugin_and_recipes import write_recipe_stage


def test_publish_converts_the_good_recipe_and_records_the_broken_one(tmp_path):
    recipe = tmp_path / "recipes.usda"
    write_recipe_stage(recipe, [
        ("Good", ["/Chars/Ada", "/Chars/Bram"], "./good.usdc"),
        ("Broken", ["/Chars/Ada", "/Chars/Ghost"], "./broken.usdc"),
    ])
    results = hooks.publish(str(recipe))
    steps = [(r.step, r.instance.rsplit(":", 1)[-1], r.success) for r in results]
    assert steps == [
        ("collect", str(recipe).rsplit(":", 1)[-1], True),
        ("validate", "/Good", True),
        ("extract", "/Good", True),
        ("integrate", "/Good", True),
        ("validate", "/Broken", False),
    ]
    broken = results[-1]
    assert broken.messages == [f"{recipe}:/Broken: training character /Chars/Ghost does not exist on the stage (check the relationship and the references)"]
    assert (tmp_path / "good.usdc").exists() and not (tmp_path / "broken.usdc").exists()


def test_collect_on_a_stage_without_recipes_is_a_failed_record(tmp_path):
    from usd_helpers import SAMPLES

    instances, record = hooks.collect(os.path.join(SAMPLES, "Ada.usdc"))
    assert instances == [] and not record.success
    assert "no prim has the BlendsynthRecipeAPI applied" in record.messages[0]
    instances, record = hooks.collect(str(tmp_path / "missing.usda"))
    assert not record.success and "no such file" in record.messages[0]
