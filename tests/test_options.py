"""Options are declared once: the table drives the CLI, the recipe attributes, the schema and the README."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd

from blendsynth.cli import build_parser
from blendsynth.options import JobOptions, SynthOptions, readme_table, recipe_attribute, specs, usd_type

from usd_helpers import ROOT, SAMPLES, run_cli

SCULPT = os.path.join(SAMPLES, "sculpt.usdc")
TRAINING = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Cleo")]


#: What each failure says to run: the command that rewrites the generated text (tested below).
REGENERATE_README = "README.md is out of date: run python -m blendsynth.cli.reference --write-readme"
REGENERATE_SCHEMA = "the schema is out of date: run python schemas/generate.py (then pip install -e . if the package is not editable)"


def test_the_readme_option_table_is_the_generated_one():
    text = Path(os.path.join(ROOT, "README.md")).read_text()
    block = re.search(r"<!-- options:begin[^\n]*-->\n(.*?)<!-- options:end -->", text, re.S)
    assert block, "README.md lost its options:begin/options:end markers"
    assert block.group(1) == readme_table(), f"the option table in {REGENERATE_README}"


def stale_readme(tmp_path):
    """A copy of README.md whose two generated blocks are out of date (a row gone, a row that is no more)."""
    text = Path(os.path.join(ROOT, "README.md")).read_text()
    stale = text.replace(readme_table(), readme_table().rsplit("\n", 2)[0] + "\n", 1)
    from blendsynth.cli.reference import readme_tables

    stale = stale.replace(readme_tables(), readme_tables() + "| `blendsynth gone` | a command that was |\n", 1)
    assert stale != text and stale.count("options:begin") == 1
    path = tmp_path / "README.md"
    path.write_text(stale)
    return text, path


def test_write_readme_rewrites_the_generated_blocks_in_place_and_leaves_the_rest(tmp_path):
    from blendsynth.cli.reference import write_readme

    text, path = stale_readme(tmp_path)
    assert write_readme(str(path)) is True
    assert path.read_text() == text  # the README as committed: both blocks regenerated, nothing else touched
    assert write_readme(str(path)) is False  # and an up-to-date README is left alone
    path.write_text(text.replace("<!-- cli:end -->", ""))
    with pytest.raises(SystemExit, match="no <!-- cli:begin --> ... <!-- cli:end --> markers"):
        write_readme(str(path))
    assert path.read_text() == text.replace("<!-- cli:end -->", "")  # not half-written


@pytest.mark.slow
def test_the_write_readme_command_is_the_one_the_failures_name(tmp_path):
    text, path = stale_readme(tmp_path)
    command = REGENERATE_README.split("run ")[1].split()
    assert command[:2] == ["python", "-m"]
    res = subprocess.run([sys.executable, *command[1:]], cwd=tmp_path, capture_output=True, text=True)
    assert res.returncode == 0 and res.stderr == "" and res.stdout == ""
    assert path.read_text() == text


def test_the_readme_command_line_summary_is_the_parsers():
    from blendsynth.cli.reference import readme_tables

    text = Path(os.path.join(ROOT, "README.md")).read_text()
    block = re.search(r"<!-- cli:begin[^\n]*-->\n(.*?)<!-- cli:end -->", text, re.S)
    assert block, "README.md lost its cli:begin/cli:end markers"
    assert block.group(1) == readme_tables(), f"the command line summary in {REGENERATE_README}"
    assert "(docs/cli.md)" in text  # and it links the full reference


def test_docs_cli_md_is_the_generated_reference_of_every_subcommand_and_flag_as_help_says_it():
    from blendsynth.cli.reference import cli_reference

    text = Path(os.path.join(ROOT, "docs", "cli.md")).read_text()
    assert text == cli_reference(), "docs/cli.md is out of date: run python -m blendsynth.cli.reference > docs/cli.md"
    sections = dict(zip(*[iter(re.split(r"^## blendsynth (\S+)\n", text, flags=re.M)[1:])] * 2))
    parser = build_parser()
    assert list(sections) == list(parser.subcommands)
    for name, sub in parser.subcommands.items():
        shown = "".join(sub.format_help().split())  # (argparse wraps lines, also after hyphens)
        for action in sub._actions:
            if action.help == "show this help message and exit":
                continue
            assert all(f"`{f}" in sections[name] for f in action.option_strings), (name, action.dest)
            assert "".join(action.help.replace("%%", "%").split()) in shown, (name, action.dest)  # what --help says
            words = action.help.replace("%%", "%").split(" (default")[0]
            assert words.replace("|", "\\|") in sections[name], (name, action.dest)  # is what docs/cli.md says


@pytest.mark.slow
def test_the_reference_script_prints_docs_cli_md():
    res = subprocess.run([sys.executable, "-m", "blendsynth.cli.reference"], capture_output=True, text=True)
    assert res.returncode == 0 and res.stderr == ""
    assert res.stdout == Path(os.path.join(ROOT, "docs", "cli.md")).read_text()


def test_the_reference_script_refuses_extra_arguments_as_a_usage_error_and_touches_no_file(tmp_path, capsys):
    from blendsynth.cli.reference import main

    readme = tmp_path / "README.md"
    readme.write_text("untouched")
    with pytest.raises(SystemExit) as stop:
        main(["--write-readme", str(readme), "b"])
    assert stop.value.code == 2 and "unrecognized arguments: b" in capsys.readouterr().err
    assert readme.read_text() == "untouched"


def test_every_option_with_a_flag_is_on_synth_with_its_default_and_help():
    synth = next(a for a in build_parser()._subparsers._group_actions[0].choices.items() if a[0] == "synth")[1]
    by_dest = {a.dest: a for a in synth._actions}
    for _, name, default, spec in specs():
        if spec.flag is None:
            assert name not in by_dest
            continue
        action = by_dest[name]
        assert spec.flag in action.option_strings and all(a in action.option_strings for a in spec.aliases)
        assert action.default == default and action.help.startswith(spec.help)
        assert action.help.count("(default") == 1, action.help  # said once: "(default: all ...) (default all)" was twice


def test_the_registered_schema_fallbacks_are_the_defaults_exactly():
    defs = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("BlendsynthRecipeAPI")
    assert defs is not None
    for _, _name, default, spec in specs():
        if not spec.recipe:
            continue
        prop = defs.GetSchemaAttributeSpec(recipe_attribute(spec))
        assert prop is not None, f"{recipe_attribute(spec)} is not in the registered schema; {REGENERATE_SCHEMA}"
        assert str(prop.typeName) == usd_type(default, spec), f"{recipe_attribute(spec)}'s type: {REGENERATE_SCHEMA}"
        fallback = prop.default
        stale = f"{recipe_attribute(spec)}'s fallback {fallback!r} is not the default {default!r}; {REGENERATE_SCHEMA}"
        if default is None:
            assert fallback is None or fallback == "" or len(fallback) == 0, stale
        else:
            assert fallback == default and type(default)(fallback) == default, stale
        if isinstance(default, float):
            assert prop.typeName == Sdf.ValueTypeNames.Double  # carries 0.002 exactly, not 0.0020000000949949026


@pytest.mark.slow
@pytest.mark.parametrize(
    "args,message",
    [
        (["--confidence", "0.5"], "argument --confidence: must be 0 (off) or a number from 1 to 1e+06, got 0.5"),
        (["--alpha", "-1"], "argument --alpha: must be a number from 0 to 1e+06, got -1.0"),
        (["--alpha", "nan"], "argument --alpha: must be a number from 0 to 1e+06, got nan"),
        (["--alpha", "1e300"], "argument --alpha: must be a number from 0 to 1e+06, got 1e+300"),
        (["--set-size", "0"], "argument --set-size: must be a whole number from 1 to 6, got 0"),
        (["--set-size", "20"], "argument --set-size: must be a whole number from 1 to 6, got 20"),
        (["--set-size", "two"], "argument --set-size: must be a whole number, got 'two'"),
        (["--samples", "1.5"], "argument --samples: must be a whole number, got '1.5'"),
        (["--screen", "0"], "argument --screen: must be a number from 1e-06 to 1e+06, got 0.0"),
        (
            ["--keep-sculpt-above", "0"],
            "argument --keep-sculpt-above: must be a size (a fraction of the bounding-box diagonal; inf = the paper's method) from 0.0001 to 10000, or inf, got 0.0",
        ),
        (["--keep-sculpt-above", "nan"], "argument --keep-sculpt-above: must be a size"),
        (
            ["--keep-sculpt-above", "1e-300"],
            "argument --keep-sculpt-above: must be a size (a fraction of the bounding-box diagonal; inf = the paper's method) from 0.0001 to 10000, or inf, got 1e-300",
        ),
        (["--keep-sculpt-above", "1e300"], "from 0.0001 to 10000, or inf, got 1e+300"),
        (
            ["--compare-positions-above", "-1"],
            "argument --compare-positions-above: must be a size (a fraction of the bounding-box diagonal; inf = the paper's method) from 0.0001 to 10000, or inf, got -1.0",
        ),
        (["--compare-positions-above", "1e300"], "from 0.0001 to 10000, or inf, got 1e+300"),
        (
            ["--transition-cost", "0"],
            "argument --transition-cost: must be a cost (inf = off, the paper's model) from 1e-06 to 1e+06, or inf, got 0.0",
        ),
        (["--transition-cost", "nan"], "argument --transition-cost: must be a cost"),
        (["--transition-cost", "1e300"], "from 1e-06 to 1e+06, or inf, got 1e+300"),
        (["--transfer", "magic"], "argument --transfer: invalid choice: 'magic'"),
        (["--resolution", "4"], "argument --resolution: must be a whole number from 8 to 16384, got 4"),
    ],
)
def test_every_bad_option_value_is_bad_usage_with_one_line(tmp_path, args, message):
    res = run_cli("synth", "--target", SCULPT, "--training", *TRAINING, "--output", str(tmp_path / "o.usdc"), *args)
    assert res.returncode == 2
    errors = [l for l in res.stderr.splitlines() if "error:" in l]
    assert len(errors) == 1 and message in errors[0], res.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "command", [["bake", "x.usdc", "--out", "d", "--resolution", "99999"], ["preview", "x.usdc", "--out", "d", "--size", "8"]]
)
@pytest.mark.slow  # a command in a subprocess (its start-up is most of it)
def test_picture_sizes_are_checked_as_usage(tmp_path, command):
    res = run_cli(*command, cwd=tmp_path)
    assert res.returncode == 2 and "must be a whole number from" in res.stderr


@pytest.mark.slow
def test_a_recipe_with_nothing_authored_runs_with_the_same_options_as_synth_without_flags(tmp_path):
    import json

    recipe = tmp_path / "r.usda"
    layer = Sdf.Layer.CreateNew(str(recipe))
    stage = Usd.Stage.Open(layer)
    prim = stage.DefinePrim("/Sculpt")
    prim.GetReferences().AddReference(SCULPT, "/Sculpt")
    stage.DefinePrim("/T")
    for path in TRAINING:
        name = os.path.splitext(os.path.basename(path))[0]
        stage.DefinePrim(f"/T/{name}").GetReferences().AddReference(path, f"/{name}")
    prim.ApplyAPI("BlendsynthRecipeAPI")
    prim.CreateRelationship("blendsynth:recipe:training").SetTargets(
        [Sdf.Path(f"/T/{os.path.splitext(os.path.basename(p))[0]}") for p in TRAINING]
    )
    prim.GetAttribute("blendsynth:recipe:output").Set(Sdf.AssetPath("./c.usdc"))
    stage.SetDefaultPrim(prim)
    layer.Save()
    assert run_cli("convert", str(recipe), "--report", str(tmp_path / "c.json"), "--quiet").returncode == 0
    assert (
        run_cli(
            "synth",
            "--target",
            SCULPT,
            "--training",
            *TRAINING,
            "--output",
            str(tmp_path / "s.usdc"),
            "--report",
            str(tmp_path / "s.json"),
            "--quiet",
        ).returncode
        == 0
    )
    conv = json.loads((tmp_path / "c.json").read_text())["reports"][0]["parameters"]
    synth = json.loads((tmp_path / "s.json").read_text())["parameters"]
    assert conv == synth == SynthOptions().to_dict()
    points = []
    for name in ("c", "s"):
        stage = Usd.Stage.Open(str(tmp_path / f"{name}.usdc"))
        points.append(np.asarray(stage.GetPrimAtPath(f"/{name}/Face").GetAttribute("points").Get()))
    assert np.array_equal(points[0], points[1])


def test_options_check_their_values_in_the_python_api_too():
    from blendsynth import InputError

    with pytest.raises(InputError, match="confidence must be 0 \\(off\\) or a number from 1 to"):
        SynthOptions(confidence=0.5)
    with pytest.raises(InputError, match="expressions must be a list of expression names"):
        JobOptions(expressions=("smile", ""))


def test_the_run_flags_are_declared_once_and_checked_in_the_python_api_too():
    """--time, --strict, --max-memory and --threads come from RunFlags, for every subcommand
    that takes them, with RunFlags' help; the Python API checks the same values."""
    from blendsynth import InputError
    from blendsynth.cli import run_flags
    from blendsynth.options import RunFlags

    parser = build_parser()
    taken = {
        "synth": {"time", "strict", "max_memory", "threads"},
        "watch": {"time", "threads"},
        "convert": {"time", "strict", "max_memory", "threads"},
        "batch": {"time", "strict"},
    }
    for command, names in taken.items():
        sub = parser.subcommands[command]
        for _, name, default, spec in specs(RunFlags):
            action = next((a for a in sub._actions if spec.flag in a.option_strings), None)
            assert (action is not None) == (name in names), (command, spec.flag)
            if action is not None:
                assert action.help.replace("%%", "%") == spec.help and action.default == default
    args = parser.parse_args(["convert", "r.usda", "--time", "12", "--max-memory", "2G", "--threads", "3", "--strict"])
    assert run_flags(args) == RunFlags(time=12.0, strict=True, max_memory=2e9, threads=3)
    assert run_flags(parser.parse_args(["batch", "r.usda"])) == RunFlags()
    for bad, message in (
        (dict(threads=0), "threads must be a whole number from 1 to 256"),
        (dict(max_memory=0.5), "max_memory must be a number >= 1"),
        (dict(time=float("nan")), "time must be a finite frame number"),
    ):
        with pytest.raises(InputError, match=message):
            RunFlags(**bad)


@pytest.mark.slow
@pytest.mark.parametrize(
    "flag, value",
    [
        ("--keep-sculpt-above", "1e-4"),
        ("--keep-sculpt-above", "1e4"),
        ("--compare-positions-above", "1e-4"),
        ("--compare-positions-above", "1e4"),
        ("--transition-cost", "1e-6"),
        ("--transition-cost", "1e6"),
        ("--alpha", "1e6"),
        ("--screen", "1e-6"),
        ("--screen", "1e6"),
        ("--confidence", "1e6"),
    ],
)
def test_every_option_runs_cleanly_at_the_ends_of_its_range(tmp_path, flag, value):
    out = tmp_path / "o.usdc"
    res = run_cli("synth", "--target", SCULPT, "--training", *TRAINING[:3], "--output", str(out), flag, value, "--quiet")
    assert res.returncode == 0 and res.stderr == "", res.stderr
    v = run_cli("validate", str(out))
    assert v.returncode == 0, v.stdout


@pytest.mark.slow  # a command in a subprocess (its start-up is most of it)
def test_a_root_name_that_is_no_prim_name_is_bad_usage(tmp_path):
    res = run_cli("synth", "--target", SCULPT, "--training", *TRAINING[:2], "--output", str(tmp_path / "o.usdc"), "--name", "1 bad/name")
    assert res.returncode == 2 and "argument --name: '1 bad/name' is not a prim name" in res.stderr
    assert list(tmp_path.iterdir()) == []
