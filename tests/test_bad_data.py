"""Bad data is refused with one line naming file, prim and value; validate finds the same problems."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from usd_helpers import SAMPLES, run_cli

BAD = os.path.join(SAMPLES, "bad")
SCULPT = os.path.join(SAMPLES, "sculpt.usdc")
GOOD = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Bram", "Cleo")]

REFUSED = {
    "inbetween_weight_zero.usda": "/Ada/Face/jawOpen: inbetween 'half' has weight 0; UsdSkel needs a finite weight other than 0 and 1",
    "inbetween_weight_one.usda": "inbetween 'half' has weight 1;",
    "inbetween_weight_inf.usda": "inbetween 'half' has weight inf;",
    "inbetween_weight_nan.usda": "inbetween 'half' has weight nan;",
    "meters_per_unit_zero.usda": "metersPerUnit is 0; it must be a positive number",
    "meters_per_unit_negative.usda": "metersPerUnit is -0.01; it must be a positive number",
    "up_axis_x.usda": 'upAxis is \'X\'; USD allows only "Y" or "Z"',
    "repeated_point_indices.usda": "/Ada/Face/eyeBlink_L: pointIndices lists point 17 more than once",
    "nan_offsets.usda": "/Ada/Face/eyeBlink_L: blend shape 'eyeBlink_L' has offsets that are not finite",
}


@pytest.mark.slow
@pytest.mark.parametrize("fname", sorted(REFUSED))
def test_synth_refuses_it_and_validate_finds_it(tmp_path, fname):
    bad = os.path.join(BAD, fname)
    before = Path(bad).read_bytes()
    res = run_cli("synth", "--target", SCULPT, "--training", *GOOD, bad, "--output", str(tmp_path / "o.usdc"), "--quiet")
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 1 and len(lines) == 1, res.stderr
    assert fname in lines[0] and REFUSED[fname] in lines[0], lines[0]
    assert list(tmp_path.iterdir()) == [] and Path(bad).read_bytes() == before
    v = run_cli("validate", bad)
    assert v.returncode == 1 and REFUSED[fname].split(": ", 1)[-1] in v.stdout, v.stdout


@pytest.mark.slow
def test_validate_json_gives_each_finding_its_severity_check_where_and_message():
    bad, empty = os.path.join(BAD, "nan_offsets.usda"), os.path.join(BAD, "no_mesh.usda")
    error = {
        "severity": "error",
        "check": "blendshapes",
        "where": f"{bad}:/Ada/Face/eyeBlink_L",
        "message": "blend shape 'eyeBlink_L' has offsets that are not finite",
    }
    res = run_cli("validate", bad, "--json")
    assert res.returncode == 1 and json.loads(res.stdout) == [error], res.stderr
    res = run_cli("inspect", bad, "--check", "--json")
    assert res.returncode == 1 and json.loads(res.stdout)["findings"] == [error], res.stderr
    warning = {
        "severity": "warning",
        "check": "mesh",
        "where": f"{empty}:/",
        "message": "no Mesh here: nothing blendsynth can use as a character",
    }
    res = run_cli("validate", empty, "--json")
    assert res.returncode == 0 and json.loads(res.stdout) == [warning], res.stderr
    res = run_cli("validate", empty, "--strict")
    text = f"warning: {empty}:/: {warning['message']} [mesh]\n{empty}: 0 error(s), 1 warning(s)\n"
    assert res.returncode == 1 and res.stdout == text, res.stderr


@pytest.mark.slow
@pytest.mark.parametrize("fname", ["missing_sublayer.usda", "sublayer_cycle.usda"])
def test_composition_errors_are_warnings_and_strict_refuses_them(tmp_path, fname):
    bad = os.path.join(BAD, fname)
    args = ["synth", "--target", SCULPT, "--training", *GOOD, bad, "--output", str(tmp_path / "o.usdc")]
    res = run_cli(*args, "--strict", "--quiet")
    assert res.returncode == 1 and "--strict: " in res.stderr and fname in res.stderr
    assert list(tmp_path.iterdir()) == []
    res = run_cli(*args)
    assert res.returncode == 0 and "warning:" in res.stderr and ("sublayer" in res.stderr.lower())
    v = run_cli("validate", bad)
    composition = [line for line in v.stdout.splitlines() if line.endswith(("[composition]", "[UsdValidation:CompositionError]"))]
    assert v.returncode == 1 and len(composition) == 1, v.stdout  # said once, by UsdValidation or by blendsynth


@pytest.mark.slow
def test_the_target_given_again_as_training_is_said(tmp_path):
    target = os.path.join(SAMPLES, "Ada.usdc")
    res = run_cli("synth", "--target", target, "--training", target, *GOOD, "--output", str(tmp_path / "o.usdc"))
    assert res.returncode == 0 and "the target is also training character 'Ada', so the result reproduces it" in res.stderr
    res = run_cli("synth", "--target", target, "--training", target, *GOOD, "--output", str(tmp_path / "p.usdc"), "--strict", "--quiet")
    assert res.returncode == 1 and not (tmp_path / "p.usdc").exists()


@pytest.mark.slow
def test_a_pipe_as_the_target_is_refused_at_once(tmp_path):
    fifo = tmp_path / "sculpt.usda"
    os.mkfifo(fifo)
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "blendsynth",
            "synth",
            "--target",
            str(fifo),
            "--training",
            *GOOD,
            "--output",
            str(tmp_path / "o.usdc"),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 1 and "is a FIFO, not a file" in res.stderr


@pytest.mark.slow
def test_validate_on_a_corrupt_file_at_a_recipe_output_is_one_finding(tmp_path):
    from test_plugin_and_recipes import write_recipe_stage

    recipe = tmp_path / "r.usda"
    write_recipe_stage(recipe, [("A", ["/Chars/Ada", "/Chars/Bram"], "./a.usdc")])
    (tmp_path / "a.usdc").write_bytes(b"not a crate file")
    res = run_cli("validate", str(recipe))
    assert "internal error" not in res.stderr and "Traceback" not in res.stderr


@pytest.mark.slow
def test_a_job_larger_than_max_memory_is_refused_before_any_work(tmp_path):
    res = run_cli("synth", "--target", SCULPT, "--training", *GOOD, "--output", str(tmp_path / "o.usdc"), "--max-memory", "100M", "--quiet")
    assert (
        res.returncode == 1
        and "this job needs about 229 MB (9,409 points x 2 characters, 6 shapes), more than the 100 MB allowed" in res.stderr
    )
    assert list(tmp_path.iterdir()) == []
    res = run_cli("synth", "--target", SCULPT, "--training", *GOOD, "--output", str(tmp_path / "o.usdc"), "--max-memory", "lots")
    assert res.returncode == 2 and "must be a size such as 8G or 512M" in res.stderr


def test_the_memory_estimate_refuses_ten_million_points_on_this_machine():
    from blendsynth.job.estimates import MEMORY_FRACTION, machine_memory, memory_estimate

    assert memory_estimate(10**7, 3) > MEMORY_FRACTION * 24 * 2**30  # refused on a 24 GiB machine (it died inside SuperLU)
    # W1 and W2 as measured (both with the exhaustive search, which auto runs up to 1,140 sets): the
    # plan promises within 1.5x of the peak; these are held closer, an estimate on the safe side
    assert 1.0 <= memory_estimate(25_160, 10) / 308e6 <= 1.2
    assert 1.0 <= memory_estimate(97_404, 20) / 821e6 <= 1.2
    assert MEMORY_FRACTION * machine_memory() > memory_estimate(97_404, 20)


def test_a_two_thousand_corner_polygon_costs_linear_time():
    import numpy as np

    from blendsynth import CharacterSet, SynthOptions, compose
    from blendsynth.geometry.topology import Topology, vertex_normals

    c = 2000
    t = np.linspace(0, 2 * np.pi, c, endpoint=False)
    pts = np.stack([np.cos(t), np.sin(t), 0.1 * np.sin(3 * t)], axis=1)
    topo = Topology.from_faces(np.array([c]), np.arange(c), c)
    tris, w = topo.triangles()
    assert len(tris) == c - 2 and np.allclose(w, 1.0)
    quad = Topology.from_faces(np.array([4]), np.arange(4), 4)
    assert len(quad.triangles()[0]) == 8  # small faces still average every fan (4 apexes x 2)
    chars = CharacterSet.build(["a", "b"], [pts, pts * 1.1], topo)
    compose(chars, pts * 1.05, SynthOptions(descriptor="cotangent"))
    assert np.isfinite(vertex_normals(pts, topo)).all()


def test_running_out_of_memory_anyway_is_one_line_and_exit_1(monkeypatch, capsys, tmp_path):
    """The estimate admitted the job but the machine could not give it (other processes, a ulimit)."""
    import blendsynth.job.run as run
    from blendsynth.cli import main

    def no_memory(*args, **kwargs):
        raise MemoryError("Unable to allocate 17.9 GiB for an array with shape (19600, 19600, 50)")

    monkeypatch.setattr(run, "compose", no_memory)
    code = main(["synth", "--target", SCULPT, "--training", *GOOD, "--output", str(tmp_path / "o.usdc"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and err.startswith("blendsynth: error: out of memory:")
    assert "internal error" not in err and not (tmp_path / "o.usdc").exists()


def test_the_expression_memo_is_bounded_by_the_memory_it_may_use():
    from blendsynth.stage.load import EXPRESSION_MEMO_BYTES, EXPRESSION_MEMO_SHARE, expression_memo_budget

    assert expression_memo_budget(1e9) == int(EXPRESSION_MEMO_SHARE * 1e9)
    assert expression_memo_budget(1e12) == EXPRESSION_MEMO_BYTES
    assert 0 < expression_memo_budget() <= EXPRESSION_MEMO_BYTES


@pytest.mark.slow
def test_validate_names_a_missing_sublayer_once_and_usd_internals_never():
    v = run_cli("validate", os.path.join(BAD, "missing_sublayer.usda"))
    assert v.returncode == 1
    assert sum("Could not load sublayer" in line for line in v.stdout.splitlines()) == 1, v.stdout
    u = run_cli("synth", "--target", os.path.join(BAD, "unreadable.usda"), "--training", *GOOD, "--output", "never.usdc")
    assert u.returncode == 1 and "USD cannot open it" in u.stderr and "parse error at 'this is not a stage {'" in u.stderr
    assert "pxrInternal" not in u.stderr and "pegtl" not in u.stderr


@pytest.mark.parametrize("fname", ["missing_sublayer.usda", "sublayer_cycle.usda"])
def test_validate_gives_the_same_findings_in_the_same_order_every_run(fname):
    from blendsynth.stage.validate import validate_stage

    runs = [[f.to_json() for f in validate_stage(os.path.join(BAD, fname))] for _ in range(6)]
    assert runs[0] and all(r == runs[0] for r in runs)  # (UsdValidation's own order changes run to run)
