"""Every broken input: exit 1, one line naming the problem, no output, inputs untouched."""

from pathlib import Path
import hashlib
import re
import json
import os
import subprocess
import sys

import pytest

from usd_helpers import SAMPLES, run_cli

BAD = os.path.join(SAMPLES, "bad")
GOOD = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Cleo")]
SCULPT = os.path.join(SAMPLES, "sculpt.usdc")


def digest(paths):
    return {p: hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in paths}


CASES = [
    ("mismatched_topology.usdc", "training", r"character 'Twisted' does not share the topology of 'Ada': face 10 uses vertex"),
    ("no_default_prim.usda", "target", "the stage has no defaultPrim; set one or name the character as"),
    ("no_mesh.usda", "training", "no Mesh under the character prim"),
    ("nan_points.usdc", "training", "point 1234 is not finite"),
    ("units_metres.usdc", "training", "metersPerUnit is 1 but the target"),
    ("unreadable.usda", "training", "USD cannot open it"),
    ("does_not_exist.usda", "target", "no such file"),
]


@pytest.mark.slow
@pytest.mark.parametrize("fname,role,message", CASES, ids=[c[0] for c in CASES])
def test_bad_input_fails_with_one_clear_line_and_writes_nothing(tmp_path, fname, role, message):
    bad = os.path.join(BAD, fname)
    target, training = (bad, GOOD) if role == "target" else (SCULPT, GOOD + [bad])
    out = tmp_path / "out.usdc"
    inputs = [p for p in [target, *training] if os.path.exists(p)]
    before = digest(inputs)
    res = run_cli(
        "synth", "--target", target, "--training", *training, "--output", str(out), "--report", str(tmp_path / "r.json"), "--quiet"
    )
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("blendsynth: error: ")
    assert message in lines[0]
    assert fname in lines[0]
    assert "Traceback" not in res.stderr
    assert list(tmp_path.iterdir()) == []  # no output, no report, no temporary file
    assert digest(inputs) == before


@pytest.mark.slow
def test_output_equal_to_an_input_is_refused(tmp_path):
    target = tmp_path / "mine.usdc"
    target.write_bytes(Path(SCULPT).read_bytes())
    before = digest([str(target)])
    res = run_cli("synth", "--target", str(target), "--training", *GOOD, "--output", str(target), "--quiet")
    assert res.returncode == 1
    assert "the --output file would overwrite an input stage" in res.stderr
    assert digest([str(target)]) == before
    res = run_cli("synth", "--target", SCULPT, "--training", *GOOD, "--output", GOOD[1], "--quiet")
    assert res.returncode == 1 and "would overwrite an input stage" in res.stderr


@pytest.mark.slow
def test_a_missing_output_folder_is_created_and_one_that_cannot_be_is_named(tmp_path):
    res = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        *GOOD,
        "--output",
        str(tmp_path / "no" / "x.usdc"),
        "--report",
        str(tmp_path / "rep" / "r.json"),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "no" / "x.usdc").exists() and (tmp_path / "rep" / "r.json").exists()
    (tmp_path / "plain").write_text("")
    res = run_cli("synth", "--target", SCULPT, "--training", *GOOD, "--output", str(tmp_path / "plain" / "x.usdc"), "--quiet")
    assert res.returncode == 1 and "plain: the --output file's folder is a file; choose a folder" in res.stderr
    res = run_cli("synth", "--target", SCULPT, "--training", *GOOD, "--output", str(tmp_path / "no"), "--quiet")
    assert res.returncode == 2 and "argument --output: " in res.stderr and "is a folder; name a file in it" in res.stderr


@pytest.mark.slow
def test_units_can_be_converted_when_asked(tmp_path):
    out = tmp_path / "out.usdc"
    res = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        *GOOD,
        os.path.join(BAD, "units_metres.usdc"),
        "--output",
        str(out),
        "--convert-units",
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    assert out.exists()


@pytest.mark.slow
def test_strict_turns_warnings_into_failure(tmp_path):
    # Dov has no jawOpen inbetween: a warning, so --strict fails and writes nothing
    training = GOOD + [os.path.join(SAMPLES, "Dov.usdc")]
    res = run_cli("synth", "--target", SCULPT, "--training", *training, "--output", str(tmp_path / "o.usdc"), "--strict", "--quiet")
    assert res.returncode == 1
    assert re.search(r"--strict: \d+ warning\(s\), nothing written; first: expression 'jawOpen/half'", res.stderr)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize(
    "args",
    [
        [],
        ["synth"],
        ["synth", "--target", SCULPT],
        ["frobnicate"],
        ["synth", "--target", SCULPT, "--training", *GOOD, "--output", "x.usdc", "--alpha", "abc"],
        ["synth", "--target", SCULPT, "--training", GOOD[0], "--output", "x.usdc"],  # one training character
        ["synth", "--target", SCULPT, "--training", *GOOD, "--output", "x.png"],  # not a stage
        ["synth", "--target", SCULPT, "--training", *GOOD, "--output", "x.usdc", "--save-recipe", "r.json"],
        ["watch", "--target", SCULPT, "--training", GOOD[0], "--output", "x.usdc"],
        ["convert", "r.usda", "--output", "x.png"],
        ["synth", "--target", SCULPT, "--training", *GOOD, "--output", "x.usdc", "--log-file", "x.usda"],
        ["synth", "--target", SCULPT, "--training", *GOOD, "--output", "x.usdc", "--lock", GOOD[0]],  # no --lock-mask
        ["watch", "--target", SCULPT, "--training", *GOOD, "--output", "x.usdc", "--lock-mask", "m.png"],  # no --lock
        ["synth", "--target", SCULPT, "--training", *GOOD, "--output", "x.usdc", "--json"],  # --json is the plan's
        ["convert", "r.usda", "--json"],
        ["batch", "r.usda", "--json"],
    ],
)
def test_bad_usage_exits_2(args):
    res = run_cli(*args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 2 and ": error: " in lines[0] and lines[1].startswith("see `blendsynth") and "--help" in lines[1], res.stderr


@pytest.mark.slow
def test_output_on_a_stage_of_several_recipes_is_bad_usage_of_convert(tmp_path):
    from test_plugin_and_recipes import write_recipe_stage

    stage = tmp_path / "two.usda"
    write_recipe_stage(stage, [("A", ["/Chars/Ada", "/Chars/Bram"], "./a.usdc"), ("B", ["/Chars/Ada", "/Chars/Bram"], "./b.usdc")])
    res = run_cli("convert", str(stage), "--output", str(tmp_path / "z.usdc"))
    assert res.returncode == 2 and res.stderr.splitlines()[0].startswith("blendsynth convert: error: ")
    assert "has 2 recipes" in res.stderr and "see `blendsynth convert --help`" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two.usda"]


@pytest.mark.slow  # a command in a subprocess (its start-up is most of it)
def test_an_unknown_option_is_named_by_its_subcommand(tmp_path):
    res = run_cli("synth", "--target", SCULPT, "--training", *GOOD, "--output", str(tmp_path / "o.usdc"), "--bogus")
    assert res.returncode == 2
    assert res.stderr.splitlines() == [
        "blendsynth synth: error: unrecognized arguments: --bogus",
        "see `blendsynth synth --help` for its usage",
    ]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_set_size_above_the_number_of_characters_uses_them_all_with_a_note(tmp_path):
    report = tmp_path / "r.json"
    res = run_cli(
        "synth", "--target", SCULPT, "--training", *GOOD, "--output", str(tmp_path / "o.usdc"), "--set-size", "4", "--report", str(report)
    )
    assert res.returncode == 0, res.stderr
    rep = json.loads(report.read_text())
    assert rep["notes"] == ["set size 4 is more than the 3 training characters: every set holds all 3"]
    assert rep["warnings"] == [] and rep["solver"]["n_labels"] == 1
    assert "note: set size 4" in res.stderr


@pytest.mark.slow
def test_an_unknown_expression_is_a_one_line_error(tmp_path):
    res = run_cli(
        "synth", "--target", SCULPT, "--training", *GOOD, "--output", str(tmp_path / "o.usdc"), "--expressions", "sneeze", "--quiet"
    )
    assert res.returncode == 1 and "no training character has expression 'sneeze'" in res.stderr


@pytest.mark.slow
def test_every_file_written_must_be_distinct_and_not_an_input(tmp_path):
    out = str(tmp_path / "o.usda")
    res = run_cli("synth", "--target", SCULPT, "--training", *GOOD, "--output", out, "--overlay", out, "--quiet")
    assert res.returncode == 1 and "--output and --overlay name the same file" in res.stderr
    res = run_cli("synth", "--target", SCULPT, "--training", *GOOD, "--output", out, "--report", GOOD[0], "--quiet")
    assert res.returncode == 1 and "the --report file would overwrite an input stage" in res.stderr
    res = run_cli("synth", "--target", SCULPT, "--training", *GOOD, "--output", out, "--save-recipe", SCULPT, "--quiet")
    assert res.returncode == 1 and "the --save-recipe file would overwrite an input stage" in res.stderr
    assert list(tmp_path.iterdir()) == []


def run_without(module, *argv):
    """The command line in a process where ``module`` cannot be imported (as when it is not installed)."""
    code = f"import sys; sys.modules[{module!r}] = None\nfrom blendsynth.cli import main\nsys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True)


@pytest.mark.slow
def test_watch_without_watchfiles_says_what_to_install_and_writes_nothing(tmp_path):
    res = run_without("watchfiles", "watch", "--target", SCULPT, "--training", *GOOD, "--output", str(tmp_path / "w.usdc"))
    assert res.returncode == 1, res.stderr
    assert res.stderr.strip().splitlines() == [
        "blendsynth: error: blendsynth watch needs 'watchfiles', which is not installed; install it: pip install 'watchfiles>=0.21'"
    ]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize(
    "args,says",
    [
        (["synth", "--target", SCULPT, "--training", *GOOD, "--output", "x.usdc", "--lock", GOOD[0]], "--lock and --lock-mask go together"),
        (["synth", "--target", SCULPT, "--training", *GOOD, "--output", "x.usdc", "--json"], "argument --json: only with --plan"),
        (["batch", "r.usda", "--json"], "argument --json: only with --plan"),
    ],
)
def test_options_that_do_not_go_together_are_named_before_any_work(tmp_path, args, says):
    res = run_cli(*args, cwd=tmp_path)
    assert res.returncode == 2 and says in res.stderr.splitlines()[0], res.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_training_flags_given_several_times_are_all_used(tmp_path):
    res = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        GOOD[0],
        "--training",
        *GOOD[1:],
        "--output",
        str(tmp_path / "o.usdc"),
        "--plan",
        "--json",
    )
    assert res.returncode == 0, res.stderr
    assert [c["name"] for c in json.loads(res.stdout)["characters"]] == ["Ada", "Bram", "Cleo"]


@pytest.mark.slow
def test_the_same_training_character_twice_is_refused_unless_both_are_named(tmp_path):
    twice = [GOOD[0], GOOD[1], f"{GOOD[0]}:/Ada"]  # the same file and prim, written two ways
    res = run_cli("synth", "--target", SCULPT, "--training", *twice, "--output", str(tmp_path / "o.usdc"), "--quiet")
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Ada.usdc:/Ada: given twice as a training character" in lines[0], res.stderr
    assert "name both (A=FILE B=FILE)" in lines[0]
    assert list(tmp_path.iterdir()) == []
    res = run_cli("synth", "--target", SCULPT, "--training", f"A={GOOD[0]}", GOOD[1], GOOD[0], "--output", "o.usdc", "--plan")
    assert res.returncode == 1 and "given twice as a training character" in res.stderr  # one named is not both
    named = [f"A={GOOD[0]}", GOOD[1], f"A2={GOOD[0]}"]
    res = run_cli("synth", "--target", SCULPT, "--training", *named, "--output", str(tmp_path / "o.usdc"), "--plan", "--json")
    assert res.returncode == 0, res.stderr
    assert [c["name"] for c in json.loads(res.stdout)["characters"]] == ["A", "Bram", "A2"]


WITH_DOV = GOOD + [os.path.join(SAMPLES, "Dov.usdc")]  # Dov has jawOpen but not its inbetween 'half'
HALF = "expression 'jawOpen/half': synthesized from 3 of 4 characters; missing from Dov"


@pytest.mark.slow
def test_the_plan_warns_of_an_inbetween_some_characters_lack_as_the_run_does(tmp_path):
    out = str(tmp_path / "o.usdc")
    res = run_cli("synth", "--target", SCULPT, "--training", *WITH_DOV, "--output", out, "--plan")
    assert res.returncode == 0, res.stderr
    assert "  expression jawOpen (from all); inbetweens half (from Ada, Bram, Cleo)\n" in res.stdout
    assert f"  warning: {HALF}\n" in res.stdout
    plan = json.loads(run_cli("synth", "--target", SCULPT, "--training", *WITH_DOV, "--output", out, "--plan", "--json").stdout)
    jaw = next(e for e in plan["expressions"] if e["name"] == "jawOpen")
    assert jaw["inbetween_characters"] == {"half": ["Ada", "Bram", "Cleo"]} and HALF in plan["warnings"]
    run = run_cli("synth", "--target", SCULPT, "--training", *WITH_DOV, "--output", out)
    assert run.returncode == 0 and f"blendsynth: warning: {HALF}\n" in run.stderr


def _recipe_with_dov(path):
    from pxr import Sdf

    from test_plugin_and_recipes import write_recipe_stage

    def add_dov(stage):
        stage.DefinePrim("/Chars/Dov").GetPayloads().AddPayload(WITH_DOV[-1], "/Dov")
        stage.GetPrimAtPath("/WithDov").GetRelationship("blendsynth:recipe:training").AddTarget(Sdf.Path("/Chars/Dov"))

    write_recipe_stage(path, [("WithDov", ["/Chars/Ada", "/Chars/Bram"], "./dov.usdc")], extra=add_dov)
    return str(path)


@pytest.mark.slow
def test_a_plan_exits_1_with_the_runs_error_for_a_job_the_run_would_refuse(tmp_path):
    out = str(tmp_path / "o.usdc")
    job = ["synth", "--target", SCULPT, "--training", *WITH_DOV, "--output", out]
    for extra in (["--max-memory", "100MB"], ["--strict"]):
        run = run_cli(*job, *extra, "--quiet")
        plan = run_cli(*job, *extra, "--plan")
        assert run.returncode == 1 and plan.returncode == 1, (run.stderr, plan.stderr)
        refusal = plan.stderr.strip().splitlines()
        assert len(refusal) == 1 and refusal[0].startswith("blendsynth: error: "), plan.stderr
        if extra[0] == "--max-memory":
            assert refusal == run.stderr.strip().splitlines() and "(does NOT fit: it would be refused)" in plan.stdout
        else:
            assert refusal[0].startswith("blendsynth: error: --strict: 1 warning(s) known before the run") and HALF in refusal[0]
        assert json.loads(run_cli(*job, *extra, "--plan", "--json").stdout)["refusals"]
    recipes = _recipe_with_dov(tmp_path / "r.usda")
    for sub in (["convert", recipes, "--max-memory", "100MB"], ["batch", recipes, "--strict", "--workers", "1"]):
        res = run_cli(*sub, "--plan")
        assert res.returncode == 1, res.stderr
        errors = res.stderr.strip().splitlines()
        assert len(errors) == 1 and errors[0].startswith(f"blendsynth: error: {recipes}:/WithDov: "), res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.usda"]
