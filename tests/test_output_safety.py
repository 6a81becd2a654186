"""Safe on a farm: nothing written outside its place, nothing lost on failure or signal."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from usd_helpers import SAMPLES, run_cli

pytestmark = pytest.mark.slow  # every test here takes seconds: left out of the fast suite (`-m "not slow"`)

SCULPT = os.path.join(SAMPLES, "sculpt.usdc")
TRAINING = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Cleo")]


def synth_args(folder, *extra):
    return ["synth", "--target", SCULPT, "--training", *TRAINING, "--output", str(folder / "New.usdc"), *extra]


def snapshot(folder):
    """{relative path: bytes} of everything under ``folder`` (hidden files included)."""
    out = {}
    for root, _, files in os.walk(folder):
        for f in files:
            p = os.path.join(root, f)
            out[os.path.relpath(p, folder)] = Path(p).read_bytes()
    return out


@pytest.fixture
def previous(tmp_path):
    """A folder holding a previous good result (and its report)."""
    res = run_cli(*synth_args(tmp_path, "--report", str(tmp_path / "r.json"), "--quiet"))
    assert res.returncode == 0, res.stderr
    return tmp_path, snapshot(tmp_path)


@pytest.mark.parametrize("flag", ["--overlay", "--save-recipe", "--report"])
def test_a_bad_extra_destination_is_refused_before_any_work_and_the_previous_result_stays(previous, flag):
    folder, before = previous
    (folder / "adir.usda").mkdir()
    res = run_cli(*synth_args(folder, flag, str(folder / "adir.usda"), "--quiet"))
    # a stage path that is a folder is bad usage, known before anything is read (exit 2); a report's, exit 1
    assert res.returncode == (1 if flag == "--report" else 2) and "is a folder; name a file" in res.stderr, res.stderr
    (folder / "adir.usda").rmdir()
    assert snapshot(folder) == before


@pytest.fixture
def read_only_folder(tmp_path):
    """A folder nobody can write into, root included (chmod, else the immutable attribute)."""
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    immutable = False
    if os.access(locked, os.W_OK):  # root: permissions do not bind
        immutable = subprocess.run(["chattr", "+i", str(locked)], capture_output=True).returncode == 0
        if not immutable or os.access(locked, os.W_OK):
            pytest.skip("no way to make a folder read-only here")
    yield locked
    if immutable:
        subprocess.run(["chattr", "-i", str(locked)], check=True)
    locked.chmod(0o700)


def test_a_read_only_folder_is_one_line_and_keeps_the_previous_result(previous, read_only_folder):
    folder, before = previous
    for args in (
        ["--report", str(read_only_folder / "r.json")],
        ["--output", str(read_only_folder / "New.usdc")],
        ["--preview", str(read_only_folder / "previews")],
    ):
        res = run_cli(*synth_args(folder, "--quiet"), *args)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 1 and len(lines) == 1 and "not writable" in lines[0], (args, res.stderr)
    assert os.listdir(read_only_folder) == []
    assert {k: v for k, v in snapshot(folder).items() if not k.startswith("locked")} == before


def test_a_link_at_the_output_is_replaced_never_written_through(tmp_path):
    victim = tmp_path / "elsewhere.usda"
    victim.write_text("#usda 1.0\n")
    os.symlink(victim, tmp_path / "New.usdc")
    res = run_cli(*synth_args(tmp_path, "--quiet"))
    assert res.returncode == 0, res.stderr
    assert victim.read_text() == "#usda 1.0\n" and not os.path.islink(tmp_path / "New.usdc")
    # a link pointing at an input is an input
    os.unlink(tmp_path / "New.usdc")
    os.symlink(TRAINING[0], tmp_path / "New.usdc")
    res = run_cli(*synth_args(tmp_path, "--quiet"))
    assert res.returncode == 1 and "would overwrite an input stage" in res.stderr


def test_two_concurrent_jobs_on_one_output_leave_one_whole_result(tmp_path):
    procs = [
        subprocess.Popen([sys.executable, "-m", "blendsynth", *synth_args(tmp_path, "--quiet", "--alpha", a)], stderr=subprocess.PIPE)
        for a in ("0.002", "0.004")
    ]
    for p in procs:
        _, err = p.communicate()  # (reads and closes the pipe)
        assert p.returncode == 0, err
    assert sorted(os.listdir(tmp_path)) == ["New.usdc"]
    v = run_cli("validate", str(tmp_path / "New.usdc"))
    assert v.returncode == 0, v.stdout


def test_convert_refuses_a_report_over_the_recipe_an_input_or_an_output(tmp_path):
    recipe = tmp_path / "recipe.usda"
    assert run_cli(*synth_args(tmp_path, "--save-recipe", str(recipe), "--quiet")).returncode == 0
    for target, words in (
        (recipe, "would overwrite an input stage"),
        (TRAINING[0], "would overwrite an input stage"),
        (tmp_path / "New.usdc", "would overwrite a recipe's output"),
    ):
        before = Path(target).read_bytes()
        res = run_cli("convert", str(recipe), "--report", str(target), "--quiet")
        assert res.returncode == 1 and words in res.stderr, (target, res.stderr)
        assert Path(target).read_bytes() == before


def test_a_full_disk_while_outputs_land_keeps_everything_as_it_was(previous, monkeypatch):
    from blendsynth import outputs
    from blendsynth.job import SynthRequest, synth_stages

    folder, before = previous

    def full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(outputs.os, "fsync", full)
    req = SynthRequest(target=SCULPT, training=TRAINING, output=str(folder / "New.usdc"), overlay=str(folder / "over.usda"))
    with pytest.raises(outputs.OutputError, match="No space left on device"):
        synth_stages(req)
    assert snapshot(folder) == before


def _default_sigint():
    # a suite started in the background (`cmd &` in a script) inherits SIGINT ignored, and
    # Python then keeps it ignored; the child is given the default, as a terminal's job has
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _kill_at(folder, sig, delay, extra):
    proc = subprocess.Popen(
        [sys.executable, "-m", "blendsynth", *synth_args(folder, *extra, "--quiet")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=_default_sigint,
    )
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate()  # (waits, reads and closes the pipe)
    return proc.returncode, err.decode()


@pytest.mark.parametrize(
    "sig,kills", [(signal.SIGTERM, 20), (signal.SIGKILL, 20), (signal.SIGINT, 8)], ids=["SIGTERM", "SIGKILL", "SIGINT"]
)
def test_a_signal_at_any_point_leaves_the_previous_set_or_the_complete_new_one(previous, sig, kills):
    """Kills spread over reading, solving and writing --preview and the rest (and past the end)."""
    folder, before = previous
    extra = [
        "--overlay",
        str(folder / "over.usda"),
        "--save-recipe",
        str(folder / "recipe.usda"),
        "--preview",
        str(folder / "previews"),
        "--report",
        str(folder / "r.json"),
    ]
    t = time.perf_counter()
    assert run_cli(*synth_args(folder, *extra, "--quiet")).returncode == 0
    full = time.perf_counter() - t
    complete = snapshot(folder)
    new_names = set(complete)
    for name in new_names - set(before):  # back to the previous set for the first kill
        os.unlink(folder / name)
    for name, data in before.items():
        (folder / name).write_bytes(data)
    seen = {"previous": 0, "new": 0}
    for i in range(kills):
        state = snapshot(folder)
        code, err = _kill_at(folder, sig, full * (0.05 + 1.1 * i / (kills - 1)), extra)
        after = snapshot(folder)
        hidden = [n for n in after if os.path.basename(n).startswith(".")]
        assert not hidden, (i, hidden)
        if after == state:
            seen["previous"] += 1
        else:
            assert set(after) == new_names, (i, sorted(set(after) ^ new_names))
            assert all(after[n] == complete[n] for n in ("New.usdc", "over.usda", "recipe.usda")), i
            seen["new"] += 1
        if sig != signal.SIGKILL and code > 0:  # (< 0 or a bare KeyboardInterrupt: killed while Python was still starting)
            if "interrupted" in err or sig == signal.SIGTERM:
                name = "SIGTERM" if sig == signal.SIGTERM else "SIGINT"
                said = "nothing written" if after == state else "they are complete"
                assert code == 128 + sig and f"interrupted ({name})" in err and said in err, (code, err)
                assert "Traceback" not in err
    assert seen["previous"] > 0  # the kills did land mid-run


def test_an_output_that_can_never_be_written_is_refused_before_any_work(tmp_path):
    res = run_cli("synth", "--target", SCULPT, "--training", *TRAINING, "--output", "/proc/blendsynth/new.usdc")
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert lines[-1] == "blendsynth: error: /proc/blendsynth: the --output file's folder cannot be created: /proc is not writable"
    assert all(" read" in line for line in lines[:-1]), lines  # refused while reading: nothing composed


def test_the_private_folders_of_killed_runs_are_removed_by_the_next_run(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    abandoned = tmp / f"blendsynth-run-{gone.pid}-abcd"
    alive = tmp / f"blendsynth-run-{os.getpid()}-efgh"
    for folder in (abandoned, alive):
        folder.mkdir()
        (folder / "0-new.usdc").write_bytes(b"x" * 1000)
    env = dict(os.environ, TMPDIR=str(tmp))
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "blendsynth",
            "synth",
            "--target",
            SCULPT,
            "--training",
            *TRAINING,
            "--output",
            str(tmp_path / "o.usdc"),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        env=env,
    )
    assert res.returncode == 0, res.stderr
    assert not abandoned.exists() and alive.exists()  # a live process's folder is never touched
    assert sorted(p.name for p in tmp.iterdir()) == [alive.name]  # and the run removed its own


def test_a_signal_python_took_just_before_the_renames_waits_for_the_whole_set(tmp_path, monkeypatch):
    """A SIGINT the interpreter received before the commit blocked signals is raised only after every
    file of the set is in place (it once interrupted the renames half way: the stage, not its previews)."""
    import _thread

    # Python's own SIGINT handler, whatever the suite inherited (started with `&`, SIGINT is ignored
    # and interrupt_main would do nothing)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _interrupted_commit(tmp_path, monkeypatch, _thread)
    finally:
        signal.signal(signal.SIGINT, previous)


def _interrupted_commit(tmp_path, monkeypatch, _thread):
    from blendsynth.outputs import OutputSet

    out = OutputSet()
    names = [out.add_file(str(tmp_path / n), n) for n in ("a.usdc", "b.usda", "r.json")]
    out.add_folder(str(tmp_path / "pictures"), "--preview")
    for i, name in enumerate(names):
        with open(out.temp_for(name), "w") as f:
            f.write(f"new {i}")
    with open(os.path.join(out.staging_for(str(tmp_path / "pictures")), "sheet.png"), "w") as f:
        f.write("new sheet")
    real, calls = os.replace, []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == 1:
            _thread.interrupt_main()  # as a signal the interpreter has taken but not yet raised
        real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        with out:
            out.commit()
    assert [Path(n).read_text() for n in names] == ["new 0", "new 1", "new 2"]
    assert Path(tmp_path / "pictures" / "sheet.png").read_text() == "new sheet"
