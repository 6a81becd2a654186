"""The benchmarks run: a script under bench/ that prints the figures docs/benchmarks.md quotes
must not break when the records it reads change (bench/libraries.py's grid rows raised a
TypeError once the report's pool became a record). Each test runs one script's smallest case in
a subprocess, as a developer does, and checks the shape of every line of figures it prints.

Not here: bench/bp_schedules.py and bench/watch_latency.py (their smallest runs ~20 s on the 2-core
machine), and, to keep this file under 90 s, three whose parts the tests below run: bench/speed.py
(core.py's W1 child, e2e.py's stages, the W1 command beside a usd-core floor: ~7 s),
bench/compare_e2e.py (e2e.py's stages, the W1 command with another PYTHONPATH: ~7 s) and
bench/compare_quality.py (quality.py's cases and metrics, each side through the public API only:
~12 s)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from blender_helpers import needs_bpy

ROOT = Path(__file__).resolve().parents[1]
ICT = ROOT.parent / "shared" / "data" / "ict_face_light" / "ict_face_region.npz"
ANNY = ROOT / "bench" / ".cache" / "anny" / "anny-0.6.2-py3-none-any.whl"

S = r"[\d.]+ s"  # seconds as the scripts print them
X = r"[\d.]+x"  # a ratio
E = r"[\d.]+e[+-]\d+"  # a figure in exponent form


def bench(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "bench" / argv[0]), *argv[1:]], capture_output=True, text=True, cwd=ROOT)


def printed(*argv: str) -> list[str]:
    """The lines ``bench/ARGV[0] ARGV[1:]`` printed, once it has exited with 0."""
    done = bench(*argv)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.splitlines()


def matching(lines: list[str], *patterns: str) -> None:
    """Each pattern matches its line, in order, from the first."""
    assert len(lines) >= len(patterns), lines
    for line, pattern in zip(lines, patterns):
        assert re.fullmatch(pattern, line), (pattern, line)


@pytest.mark.slow
def test_the_libraries_benchmark_prints_both_searches_and_the_pools_figures_in_both_kinds_of_row():
    done = bench("libraries.py", "--sizes", "12", "--libraries", "faces", "--grid-sizes", "12", "--grid-libraries", "faces")
    assert done.returncode == 0, done.stderr[-2000:]
    rows = [line for line in done.stdout.splitlines() if line.strip().startswith("K= 12")]
    assert len(rows) == 6  # patchwork, mixed, the grid's library: exhaustive and pruned each
    for exhaustive, pruned in zip(rows[::2], rows[1::2]):
        assert "exhaustive" in exhaustive and "(1.0000x)" in exhaustive and exhaustive.endswith("pool -")
        assert "pruned" in pruned and re.search(r"pool \d+ rounds \(\d+ propagated\), 64 sets, \d+ samples, \d+ fits, [\d.]+ s$", pruned), (
            pruned
        )


@pytest.mark.slow
def test_the_startup_benchmark_times_both_processes_and_finds_no_optional_module_loaded_at_start_up():
    matching(
        printed("startup.py", "1"),
        rf"median of 1 runs each: import pxr\+numpy\+scipy {S}; a job's imports {S}; blendsynth --version {S}",
        rf"blendsynth's own start-up: [+-][\d.]+ s \(target <= 0\.2 s\), ratio {X}; --version \(no pxr\) {X} of the floor",
        "optional modules loaded by the command line at start-up: none",
    )


@pytest.mark.slow
def test_the_core_benchmark_prints_w1s_compose_steps_synthesis_against_its_floor_and_peak_memory():
    matching(
        printed("core.py", "W1"),
        r"W1: \d+ vertices \(3 components\), 10 characters, 50 expressions, \d+ labels on \d+ samples",
        rf"  compose    {S}  \((\w+ [\d.]+, )+\w+ [\d.]+; BP \d+ it, [\w ]+\)",
        rf"  synthesis  {S}  \(floor {S}, ratio {X}; input generation {S} excluded; \d+ threads, on one thread {S}; "
        rf"dense input, one thread {S}\)",
        rf"  total      {S}, peak RSS \d+ MB",
    )


@pytest.mark.slow
def test_the_end_to_end_benchmark_splits_the_w1_commands_time_into_its_steps():
    matching(
        printed("e2e.py"),
        r"E2E W1: \d+ points, 10 characters, 50 expressions \([\d.]+ MB of \.usdc in, [\d.]+ MB out; stages built in [\d.]+ s\)",
        rf"  wall \(subprocess, start-up included\) {S}; inside the command {S}",
        rf"  read neutrals {S}, compose {S}, read expressions {S}, synthesize {S}, author expressions {S}, save {S}",
        r"  USD reading \+ writing \d+% of the command, computing \d+%; interpreter \+ imports \d+% of wall",
    )


@pytest.mark.slow
def test_the_session_benchmark_prints_both_warm_solves_against_cold_and_the_assets_write():
    cold = rf"              vs cold: labels (equal|differ on [\d.]+% of vertices), weights max diff {E}, neutral max diff {E} x diag, energy \S+ vs \S+"
    solve = rf"  {{}}: {S} \(compose [\d.]+, neutral [\d.]+; unary re-solved on \d+ of \d+ samples, \d+ message updates\)"
    matching(
        printed("session.py", "--repeats", "1"),
        r"session on W1 \(\d+ vertices, 10 characters, 50 expressions\), \d{4}-\d\d-\d\d, \d+ cores",
        rf"  build \(read the training set once\): {S}; first solve {S}",
        solve.format("local edit"),
        r"              compose stages: (\w+ [\d.]+, )+\w+ [\d.]+",
        cold,
        solve.format("new sculpt"),
        r"              compose stages: (\w+ [\d.]+, )+\w+ [\d.]+",
        cold,
        rf"  asset with every expression written: {S} \(best of 1\)",
        r"  targets: .+",
    )


@pytest.mark.slow
def test_the_previews_benchmark_times_the_expression_sheet_the_other_sheets_and_the_uv_maps():
    matching(
        printed("previews.py"),
        r"PREVIEWS: \d+ vertices, 50 expressions at 256x256 per cell",
        rf"  expression sheet {S} \(\d+ ms per cell incl\. labels and PNG, [\d.]+ MB\)",
        rf"  contact sheet \+ composition \+ residual \(28 cells\) {S}",
        rf"  1024x1024 maps \(EXR with 13 channels \+ 2 PNG\) {S}",
    )


@pytest.mark.slow
def test_the_skin_benchmark_scores_both_blends_and_times_the_maps_from_files_beside_their_io_floor():
    lines = printed("skin.py", "--sizes", "256", "--characters", "2", "--repeat", "1")
    assert len(lines) == 2
    assert re.fullmatch(
        r"256\^2 x 2 characters: error [\d.]+ multi-band vs [\d.]+ per-texel mix \([\d.]+x\) near changes of mix \(\d+% of texels\); "
        r"seam energy [\d.]+x the truth's \(per-texel mix [\d.]+x\); 3 maps from files in [\d.]+ s \(median of 1: [\d.]+ s; "
        r"[\d.]+x the [\d.]+ s of only decoding and encoding the files, measured beside each run\), peak \d+ MB "
        r"\(the plan counts \d+ MB for the textures\)",
        lines[0],
    ), lines[0]
    (row,) = json.loads(lines[1])
    assert row["size"] == 256 and row["characters"] == 2 and row["seconds_runs"] == [row["seconds"]]
    assert all(row[k] > 0 for k in ("error_multiband", "error_per_texel", "io_floor_seconds", "peak_mb", "estimate_mb")), row


@pytest.mark.slow
def test_the_quality_benchmark_quick_prints_every_cases_table_of_methods_and_its_joints():
    lines = printed("quality.py", "--quick", "--no-rough")
    cases = ["patchwork", "mixed"] + (["ict"] if ICT.exists() else [])
    methods = [
        "blendsynth (defaults)",
        "true-label bound",
        "nearest character",
        "global blend",
        "position blend (our weights)",
        "deformation transfer (nearest)",
    ]
    for case in cases:
        title = rf"== {case}: \d+ vertices, 8 characters, \d+ shapes \(incl\. inbetweens\)"
        at = next(i for i, line in enumerate(lines) if re.fullmatch(title, line))
        assert lines[at + 1].split() == ["method", "neutral", "expr", "inbetw", "W", "L1", "dom.acc", "leak", "s"]
        rows = lines[at + 2 : at + 2 + len(methods) - (case == "ict")]
        assert [row[:40].strip() for row in rows] == [m for m in methods if case != "ict" or m != "true-label bound"]
        for row in rows:
            assert re.fullmatch(rf" *{E} +{E} +([\d.]+|-) +([\d.]+|-) +([\d.]+|-) +{E} +[\d.]+", row[40:]), row
        if case != "ict":  # the procedural cases know their skeletons
            joints = rf"== {case}, joint placement(, transition_cost=inf)? \(RMS error / diagonal\): blendsynth [\d.]+, nearest skeleton moved [\d.]+, mean skeleton moved [\d.]+"
            assert sum(bool(re.fullmatch(joints, line)) for line in lines) == 2, case
    assert sum(line.startswith("== ") and line.endswith("(incl. inbetweens)") for line in lines) == len(cases)


@pytest.mark.skipif(
    not ANNY.exists(), reason=f"the anny wheel (48 MB) is not in {ANNY.parent}: python bench/real_heads.py downloads it once"
)
@pytest.mark.slow
def test_the_real_heads_benchmark_prints_every_variant_on_both_sculpts_of_a_seed():
    lines = printed("real_heads.py", "--seeds", "1")
    matching(
        lines,
        r"MakeHuman head \(anny 0\.6\.2, CC0\): \d+ vertices, \d+ faces; 6 characters, 16 expression units",
        r"seed sculpt +variant weights L1 expressions +neutral neutral with --neutral-transitions",
    )
    rows = [re.fullmatch(r" +0 +(0\.2%|rough) +(.+?) +[\d.]+ +[\d.]+ +[\d.]+ +[\d.]+", line) for line in lines[2:]]
    assert all(rows), lines[2:]
    variants = ["defaults", "positions off", "transitions off", "both off (paper)", "transition cost 0.3", "set size 2"]
    assert [(r[1], r[2]) for r in rows] == [(sculpt, v) for sculpt in ("0.2%", "rough") for v in variants]


@pytest.mark.slow
def test_the_scaling_benchmark_quick_k_grid_prints_its_jobs_their_pools_and_the_plans_estimates():
    lines = printed("scaling.py", "--quick", "--only", "K")
    assert not [line for line in lines if "failed" in line], lines  # a job that fails is a row saying so, exit 0
    job = r"  K=(10|24) faces +"
    jobs = [line for line in lines if re.match(job, line)]
    assert len(jobs) == 4, lines  # each job's row and its pool's row
    for row in jobs[:2]:  # wall, est/wall, peak, estimate, est/peak, read, compose, shapes, write, I/O floor, cpu, load (, slopes)
        assert re.fullmatch(
            job + r"[\d.]+s +[\d.]+ +[\d.]+G +[\d.]+G +[\d.]+ +([\d.]+ +){4}[\d.]+s +[\d.]+s +[\d.]+ +(-?[\d.]+, -?[\d.]+)?", row
        ), row
    # the pools' rows: compose, labelling, pool, share, rounds, bp (those that propagated), sets, samples, weighed, fitted,
    # plan: sets, pool s, est/pool, counts/pool
    for row in jobs[2:]:
        assert re.fullmatch(job + r"([\d.]+s +){3}[\d.]+ +(\d+ +){7}[\d.]+s +([\d.]+|-) +([\d.]+|-) +(-?[\d.]+, (-?[\d.]+|-))?", row), row
    rounds, propagated, sets = jobs[3].split()[6:9]  # K = 24: the pruned search, so its pool ran
    assert int(rounds) >= int(propagated) > 0 and int(sets) > 0, jobs[3]
    assert any(
        re.fullmatch(r"  growth over K = 10-24 \(log-log fit\): wall K\^[\d.]+, compose K\^[\d.]+; peak at K=24: [\d.]+ GB", line)
        for line in lines
    )
    assert any(line.startswith("the pool's model on 1 jobs: plan/measured pool seconds ") for line in lines)
    # the estimates' line, then (a loaded machine: the suite beside it) the jobs outside the plan's bounds
    at = next(i for i, line in enumerate(lines) if line.startswith("estimates over 2 jobs: memory/peak "))
    assert all(line.startswith("  outside the bounds (") for line in lines[at + 1 :]), lines[at:]


@pytest.mark.slow
def test_the_job_profile_prints_the_profile_the_pools_counts_and_the_steps():
    lines = printed("profile_job.py", "faces", "24", "--rows", "3")
    assert any("Ordered by: cumulative time" in line for line in lines)
    pool = json.loads(next(line for line in lines if line.startswith("pool: "))[len("pool: ") :])
    assert set(pool) == {"rounds", "propagated", "samples", "weighed", "sets", "fitted", "seconds"} and pool["rounds"] > 0, pool
    steps = json.loads(lines[-1][len("steps: ") :])
    assert {"read", "compose", "synthesize", "write", "total"} <= set(steps), steps


@pytest.mark.slow
def test_the_batch_benchmark_runs_serial_converts_and_one_batch_on_a_cluster():
    lines = printed("batch.py", "--recipes", "1", "--workers", "1")
    matching(
        lines,
        r"batch benchmark: 1 W1 recipes \(25k points, 10 characters, 50 expressions\), one training set; stages built in [\d.]+ s; \d+ cores",
        rf"  serial convert, one process per recipe: +{S} \({S} per recipe\)",
        rf"  batch --workers 1: +{S} \({S} per recipe, cluster start-up included\); speed-up {X} \(target >= 1\.6x\)",
        rf"  training set reused by 0 of 1 tasks; task time median {S} \(first on a worker {S}\)",
        r"  worker \S+: peak RSS \d+ MB",
    )
    assert len(lines) == 5  # one worker


@needs_bpy
@pytest.mark.slow
def test_the_blender_live_benchmark_times_edits_to_the_scene_the_solves_and_the_ui_ticks():
    lines = [line for line in printed("blender_live.py", "--case", "small", "--repeats", "1") if not line.startswith("USD import of ")]
    edit = rf"  {{}} edit: quick in the scene [\d.]+ / {S}, exact [\d.]+ / {S} \(best / median of 2\)"
    solves = rf"  the worker's {{}} solves \(with their arrays\): median {S} wall, {S} of the process's CPU \(load average [\d.]+\)"
    ticks = r"  main-thread ticks \({}\): \d+, longest [\d.]+ ms, 99th percentile [\d.]+ ms, median [\d.]+ ms"
    matching(
        lines,
        r"Blender live \(\d{4}-\d\d-\d\d \d\d:\d\d, \d+ cores\)",
        rf"live on small \([\d,]+ points\): first exact answer in the scene {S} \(reads the library\)",
        edit.format("local"),
        edit.format("broad"),
        solves.format("quick"),
        solves.format("exact"),
        ticks.format("wall clock"),
        ticks.format("main thread's CPU"),
        rf"  an option changed: its exact answer in the scene {S} after the change \(0\.3 s of it the settle\), \d+ ticks, "
        r"longest [\d.]+ ms wall \([\d.]+ ms of the main thread's CPU\)",
        r"  targets \(W1\): .+",
    )


@needs_bpy
@pytest.mark.slow
def test_the_blender_round_trip_passes_every_check_on_the_skinned_samples():
    lines = printed("blender_roundtrip.py")
    assert lines[-1] == "round trip: ok", lines
    assert lines[0].startswith("blendsynth: wrote ") and " 4 characters, " in lines[0], lines[0]
    assert lines[1].startswith("training characters as Blender exported them: ada_blender, bram_blender, cleo_blender, esme_blender ")
    assert lines[2].startswith("result in Blender: armature bones ['Head', 'Jaw', 'LeftEye', 'Neck', 'RightEye']; mesh "), lines[2]
    joints = [line for line in lines if line.startswith("  joint ")]
    assert len(joints) == 5 and all(re.fullmatch(r"  joint [\w/]+: moved from (\w+ [\d.]+, ){3}\w+ [\d.]+", j) for j in joints), joints


@pytest.mark.slow
def test_the_jobs_comparison_prints_both_searches_side_by_side_for_each_job():
    rows = printed("compare_jobs.py", "--searches", "-n", "1", "faces:10")
    matching(
        rows,
        rf"faces K=10 \(pruned / exhaustive, median of 1\): wall [\d.]+ / [\d.]+ s \({X}\), compose [\d.]+ / [\d.]+ s \({X}\), "
        rf"rounds [\d.]+ / 0\.00 s \(share [\d.]+ / 0\.00\), plan / wall {X} / {X}, energy [\d.]+ / [\d.]+ \({X}\), load [\d.]+",
    )
