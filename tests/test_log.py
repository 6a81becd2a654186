"""Messages (issue 30): progress with named sub-steps and time left, Python logging, --log-file, --quiet."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import signal
import warnings
from pathlib import Path

import pytest

from blendsynth import cli, log
from blendsynth.job import SynthRequest, convert_recipes, synth_stages
from usd_helpers import SAMPLES, run_cli

from test_plugin_and_recipes import write_recipe_stage

SCULPT = os.path.join(SAMPLES, "sculpt.usdc")
FIVE = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Cleo", "Dov", "Esme")]


class _Terminal(io.StringIO):
    def isatty(self):
        return True


@contextlib.contextmanager
def _terminal(name):
    """(terminal, its ProgressLine, a logger printing there) as the command line sets them up."""
    term = _Terminal()
    line = log.ProgressLine(term)
    handler = log._TerminalHandler(term, line)
    logger = logging.getLogger(f"blendsynth.{name}")
    logger.addHandler(handler)
    logger.propagate = False
    logger.setLevel(logging.INFO)
    try:
        yield term, line, logger
    finally:
        logger.removeHandler(handler)


def test_on_a_terminal_progress_is_one_line_redrawn_in_place_and_ended_before_a_message():
    with _terminal("test_terminal") as (term, line, logger):
        line("read", 0.0)
        line("compose: forms", 0.05)
        line("compose: labelling, iteration 3 of at most 60", 0.45)
        assert "\n" not in term.getvalue() and term.getvalue().count("\r\x1b[K") >= 2
        logger.warning("something to say")
        out = term.getvalue()
        assert out.endswith("\nblendsynth: warning: something to say\n")  # the drawn line was ended first
        logger.error("x.png: OpenImageIO could not read rows 0-256: Read error\nPNG read error: IDAT\nPNG library error\n")
        assert term.getvalue().endswith(
            "\nblendsynth: error: x.png: OpenImageIO could not read rows 0-256: Read error; PNG read error: IDAT; PNG library error\n"
        )
        line("synthesize: shape 1 of 2 (jawOpen)", 0.5)
        line.end_line()
        assert term.getvalue().endswith("synthesize: shape 1 of 2 (jawOpen) ·  50%\n")


def test_in_a_log_progress_is_plain_lines_one_per_step_and_sub_steps_at_debug(caplog):
    line = log.ProgressLine(None)
    with caplog.at_level(logging.DEBUG, logger="blendsynth.progress"):
        line("read", 0.0)
        for it in range(1, 6):
            line(f"compose: labelling, iteration {it} of at most 60", it / 60)
        line("synthesize: neutral", 0.0)
    info = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO]
    debug = [r.getMessage() for r in caplog.records if r.levelno == logging.DEBUG]
    assert [m.split("] ", 1)[1].split(" ·")[0] for m in info] == [
        "read",
        "compose: labelling, iteration 1 of at most 60",
        "synthesize: neutral",
    ]
    assert len(debug) == 4 and all("labelling, iteration" in m for m in debug)


def test_the_time_left_is_said_once_a_step_has_run_a_while():
    assert log.time_left(0.5, 0.5) is None  # too early to tell
    assert log.time_left(10.0, 0.01) is None  # too little done
    assert log.time_left(10.0, 0.25) == pytest.approx(30.0)
    assert log.eta_text(30.0) == "about 30 s left" and log.eta_text(600) == "about 10 min left"
    assert log.eta_text(7200) == "about 2.0 h left"


def test_a_host_gets_the_messages_through_logging_and_nothing_on_its_terminal(tmp_path, caplog, capfd):
    req = SynthRequest(target=SCULPT, training=FIVE, output=str(tmp_path / "new.usdc"))
    with caplog.at_level(logging.INFO, logger="blendsynth"):
        report = synth_stages(req)
    said = [(r.name, r.levelname, r.getMessage()) for r in caplog.records]
    assert report.warnings and all(("blendsynth", "WARNING", w) in said for w in report.warnings)
    assert all(("blendsynth", "INFO", f"note: {n}") in said for n in report.notes)
    out, err = capfd.readouterr()
    assert out == "" and "missing from Dov" not in err  # the terminal lines are the command line's, not the library's


@pytest.mark.slow
def test_log_file_has_every_step_the_messages_and_the_result(tmp_path):
    logf = tmp_path / "farm" / "job.log"  # its folder is made
    res = run_cli("synth", "--target", SCULPT, "--training", *FIVE, "--output", str(tmp_path / "new.usdc"), "--log-file", str(logf))
    assert res.returncode == 0, res.stderr
    text = logf.read_text()
    for part in (
        "read: character 5 of 5",
        "compose: forms",
        "compose: labelling, iteration 1 of at most",
        "compose: interpolation",
        "synthesize: shape 5 of 5",
        "WARNING blendsynth: expression 'jawOpen/half'",
        f"INFO    blendsynth: wrote {tmp_path / 'new.usdc'}",
    ):
        assert part in text, part
    # the terminal (not a tty here) has plain lines, one per step, and the same warning once
    assert res.stderr.count("missing from Dov") == 1 and "labelling, iteration" not in res.stderr
    again = run_cli("synth", "--target", SCULPT, "--training", *FIVE[:2], "--output", str(tmp_path / "n2.usdc"), "--log-file", str(logf))
    assert again.returncode == 0 and logf.read_text().startswith(text)  # appended to, as a farm's log is


@pytest.mark.slow
def test_quiet_prints_nothing_on_success_and_one_line_on_failure(tmp_path):
    ok = run_cli("synth", "--target", SCULPT, "--training", *FIVE, "--output", str(tmp_path / "new.usdc"), "--quiet")
    assert ok.returncode == 0 and ok.stderr == "" and ok.stdout == ""
    bad = run_cli("synth", "--target", str(tmp_path / "none.usdc"), "--training", *FIVE, "--output", str(tmp_path / "b.usdc"), "--quiet")
    assert bad.returncode == 1 and bad.stderr.splitlines() == [f"blendsynth: error: {tmp_path / 'none.usdc'}: no such file"]


def test_quiet_keeps_what_libraries_print_off_the_terminal_and_an_internal_error_traceback_goes_to_the_log(tmp_path, monkeypatch, capfd):
    def noisy(args):
        os.write(2, b"Warning: in SdfPath at line 151 of sdf/path.cpp -- a C++ diagnostic\n")  # as USD writes them
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.warn("invalid value encountered in divide", RuntimeWarning, stacklevel=1)  # as numpy does
        raise RuntimeError("boom")

    monkeypatch.setitem(cli.COMMANDS, "plugin-path", noisy)
    logf = tmp_path / "run.log"
    assert cli.main(["plugin-path", "--quiet", "--log-file", str(logf)]) == 1
    err = capfd.readouterr().err
    assert err.splitlines() == ["blendsynth: internal error: RuntimeError: boom (rerun with --verbose for details; please report it)"]
    text = logf.read_text()
    assert "Traceback (most recent call last)" in text and "RuntimeError: boom" in text
    assert "invalid value encountered in divide" in text  # Python warnings are logged too
    # and without --quiet the terminal shows the warning (not the traceback: that is --verbose's)
    assert cli.main(["plugin-path"]) == 1
    err = capfd.readouterr().err
    assert "invalid value encountered" in err and "Traceback" not in err and "C++ diagnostic" in err
    assert cli.main(["plugin-path", "--verbose"]) == 1
    assert "Traceback (most recent call last)" in capfd.readouterr().err


@pytest.mark.slow  # a command in a subprocess (its start-up is most of it)
@pytest.mark.parametrize("path,why", [("x.usda", "looks like a stage"), ("{folder}", "is a folder")])
def test_a_log_file_that_is_an_asset_or_a_folder_is_bad_usage(tmp_path, path, why):
    out = str(tmp_path / "new.usdc")
    path = path.format(folder=tmp_path)
    res = run_cli("synth", "--target", SCULPT, "--training", *FIVE[:2], "--output", out, "--log-file", path)
    assert res.returncode == 2 and why in res.stderr.splitlines()[0] and "--log-file" in res.stderr
    assert not os.path.exists(out)


@pytest.mark.slow  # a command in a subprocess (its start-up is most of it)
def test_a_log_file_is_never_one_of_the_commands_own_files(tmp_path):
    stage = tmp_path / "character.log"  # a stage under an odd name: still never appended to
    stage.write_bytes(Path(FIVE[0]).read_bytes())
    res = run_cli("inspect", str(stage), "--log-file", str(stage))
    assert res.returncode == 2 and f"'{stage}' is an input (the stage); name another" in res.stderr
    assert stage.read_bytes() == Path(FIVE[0]).read_bytes()


@pytest.mark.slow  # a command in a subprocess (its start-up is most of it)
def test_a_log_file_that_links_to_a_training_character_names_the_character_it_really_is(tmp_path):
    link = tmp_path / "cleo.log"
    link.symlink_to(FIVE[2])
    out = tmp_path / "o.usdc"
    res = run_cli("synth", "--target", SCULPT, "--training", *FIVE[:3], "--output", str(out), "--log-file", str(link))
    line = res.stderr.splitlines()[0]  # (then argparse's pointer to --help)
    assert res.returncode == 2 and line.endswith(
        f"argument --log-file: '{link}' is a link to {FIVE[2]}, an input (--training); name another"
    )
    assert "own files" not in res.stderr and not out.exists() and Path(FIVE[2]).read_bytes() == link.read_bytes()


@pytest.mark.slow  # a command in a subprocess (its start-up is most of it)
def test_a_training_character_is_never_a_log_file(tmp_path):
    res = run_cli("synth", "--target", SCULPT, "--training", *FIVE[:2], "--output", str(tmp_path / "o.usdc"), "--log-file", FIVE[1])
    assert res.returncode == 2 and "--log-file" in res.stderr.splitlines()[0]


@pytest.mark.slow  # a command in a subprocess (its start-up is most of it)
def test_convert_names_the_recipe_each_progress_line_is_about(tmp_path, caplog):
    stage = tmp_path / "recipes.usda"
    chars = ["/Chars/Ada", "/Chars/Bram", "/Chars/Third"]
    write_recipe_stage(stage, [("First", chars[:2], "./first.usdc"), ("Second", chars, "./second.usdc")])
    heard = []
    result = convert_recipes(str(stage), progress=lambda s, f: heard.append(s))
    assert not result.failures, result.failures
    assert any(s.startswith("recipe 1 of 2 (/First): compose") for s in heard)
    assert any(s.startswith("recipe 2 of 2 (/Second): synthesize: shape") for s in heard)
    line = log.ProgressLine(None).with_prefix("recipe 2 of 2 (/Second)")  # what the command line passes
    with caplog.at_level(logging.INFO, logger="blendsynth.progress"):
        line("compose", 0.0)
    assert "recipe 2 of 2 (/Second): compose" in caplog.records[0].getMessage()


def test_every_subcommand_takes_log_file_quiet_and_verbose():
    for name, sub in cli.build_parser().subcommands.items():
        flags = {f for action in sub._actions for f in action.option_strings}
        assert {"--log-file", "--quiet", "--verbose"} <= flags, name
    # and the flags that mean the same everywhere say the same everywhere (declared once: cli.JOB_FLAGS)
    helps = {}
    for sub in cli.build_parser().subcommands.values():
        for action in sub._actions:
            for f in action.option_strings:
                if f in ("--time", "--threads", "--max-memory", "--plan", "--log-file", "--quiet", "--verbose"):
                    helps.setdefault(f, set()).add(action.help)
    assert all(len(h) == 1 for h in helps.values()), helps


def test_a_batch_says_how_long_it_has_left_after_each_recipe():
    from blendsynth.hosts.batch import BatchRecord

    ok = BatchRecord(recipe="s.usda:/A", output="/o/a.usdc", outcome="ok", seconds=4.0, worker="tcp://w1")
    level, line = cli.batch_record_line(ok, 2, 8, elapsed=10.0)  # 5 s a recipe so far: 6 more take 30 s
    assert level == logging.INFO and line == "[2/8] s.usda:/A: wrote /o/a.usdc (4.0 s on tcp://w1); about 30 s left"
    failed = BatchRecord(recipe="s.usda:/B", output=None, outcome="failed", seconds=1.0, worker="w", reason="s.usda:/B: no such character")
    level, line = cli.batch_record_line(failed, 3, 8, elapsed=600.0)
    assert level == logging.ERROR and line.endswith("no such character; about 17 min left")
    assert not cli.batch_record_line(ok, 8, 8, elapsed=40.0)[1].endswith("left")  # the last: nothing left
    assert not cli.batch_record_line(ok, 1, 8, elapsed=0.5)[1].endswith("left")  # too early to tell


def test_a_sigterm_that_comes_back_out_of_usd_as_another_error_is_an_interruption(monkeypatch, capfd):
    from blendsynth import outputs

    def landed_inside_usd(args):  # the handler ran (and raised) inside a USD call, which then failed otherwise
        outputs.SIGNALLED.append(signal.SIGTERM)
        raise TypeError("No to_python (by-value) converter found for C++ type: ArResolverContext")

    monkeypatch.setitem(cli.COMMANDS, "plugin-path", landed_inside_usd)
    try:
        assert cli.main(["plugin-path", "--quiet"]) == 128 + signal.SIGTERM
    finally:
        outputs.SIGNALLED.clear()
    lines = capfd.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("blendsynth: interrupted (SIGTERM)") and "internal error" not in lines[0]


INTERRUPTED = "blendsynth: interrupted (SIGINT); nothing written, previous outputs kept"


@pytest.mark.slow
@pytest.mark.parametrize("command", ["module", "console script"])
def test_a_ctrl_c_in_the_first_second_is_the_one_line_of_an_interruption(tmp_path, command):
    """SIGINT to freshly started processes, landing while numpy, scipy and USD are being imported
    (early in the first second: the imports once ran before the handler was in place) and later."""
    import subprocess
    import sys
    import time

    exe = [sys.executable, "-m", "blendsynth"] if command == "module" else [os.path.join(os.path.dirname(sys.executable), "blendsynth")]
    argv = exe + ["synth", "--target", SCULPT, "--training", *FIVE, "--output", str(tmp_path / "o.usdc")]
    said = 0
    for delay in (0.15, 0.25, 0.35, 0.45, 0.6, 0.9):
        # (SIGINT left at Python's default even where the suite was started with it ignored, as by `&`)
        proc = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        if proc.returncode == -signal.SIGINT and not err:
            continue  # the signal came before the interpreter had its handler: nothing ran
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, (delay, err)
        # 130, or killed by SIGINT (which a shell shows as 130): CPython ends so when the interrupt passed
        # through an exec() of a string (scipy's import has one) on its way to the handler
        assert proc.returncode in (128 + signal.SIGINT, -signal.SIGINT), (delay, proc.returncode, err)
        assert err.strip().splitlines()[-1] == INTERRUPTED, (delay, err)
        said += 1
    assert said >= 4
    assert not (tmp_path / "o.usdc").exists()


@pytest.mark.slow
@pytest.mark.parametrize("udim", [False, True], ids=["one tile", "UDIM tiles"])
def test_texture_progress_runs_to_100_percent_when_the_maps_are_blended_together(tmp_path, udim):
    """Three maps (diffuse, normal, roughness) blended in the same bands: the step's fraction is
    theirs together (it stopped at 33%, so the time left read 3x too long)."""
    import re

    from usd_helpers import textured_character

    training = [
        textured_character(os.path.join(SAMPLES, f"{n}.usdc"), str(tmp_path / f"{n}.usda"), (0.6, 0.45, 0.35), seed=i, udim=udim)
        for i, n in enumerate(("Ada", "Bram", "Cleo"))
    ]
    res = run_cli(
        "synth",
        "--target",
        SCULPT,
        "--training",
        *training,
        "--output",
        str(tmp_path / "out" / "N.usdc"),
        "--log-file",
        str(tmp_path / "l.log"),
    )
    assert res.returncode == 0, res.stderr
    shown = [int(m) for m in re.findall(r"\] textures(?:: [^·]*)? · +(\d+)%", (tmp_path / "l.log").read_text())]
    assert shown and shown == sorted(shown) and shown[-1] == 100, shown


def _on_a_terminal(*args):
    """(exit code, what the command wrote to its stderr) with stderr a pseudo-terminal, as a user's."""
    import pty
    import subprocess
    import sys

    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "blendsynth", *args], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the command closed its end
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    return proc.wait(timeout=60), b"".join(chunks).decode()


def _shown(text: str) -> list[str]:
    """The lines a terminal is left showing: each as its last erase (\\r ESC[K) left it."""
    rows = [row.split("\r\x1b[K")[-1] for row in text.replace("\r\n", "\n").split("\n")]
    return [row for row in rows if row.strip()]


@pytest.mark.slow
def test_a_failed_step_leaves_only_its_error_on_the_terminal(tmp_path):
    bad = os.path.join(SAMPLES, "bad", "nan_points.usdc")
    code, text = _on_a_terminal("synth", "--target", SCULPT, "--training", *FIVE[:2], bad, "--output", str(tmp_path / "o.usdc"))
    assert code == 1
    assert "\r\x1b[K" in text and "read" in text  # the progress line was drawn
    shown = _shown(text)
    assert len(shown) == 1 and shown[0].startswith("blendsynth: error: ") and "nan_points.usdc" in shown[0], shown
    assert list(tmp_path.iterdir()) == []


def test_an_error_erases_the_progress_line_and_other_messages_end_it():
    with _terminal("test_erase") as (term, line, logger):
        line("read", 0.0)
        logger.info("note: something")
        line("compose", 0.5)
        logger.error("it failed")
    assert _shown(term.getvalue()) == [
        "blendsynth: [   0.00 s] read ·   0%",
        "blendsynth: note: something",
        "blendsynth: error: it failed",
    ]


def test_a_ctrl_c_that_python_wraps_in_another_error_is_still_an_interruption(monkeypatch, capsys, tmp_path):
    import blendsynth.cli as cli

    class Interrupted:  # what a Ctrl-C during a dataclass's creation (a lazy import) comes out as
        def __set_name__(self, owner, name):
            raise KeyboardInterrupt

    def command(args):
        class Record:
            field = Interrupted()

    monkeypatch.setitem(cli.COMMANDS, "validate", command)
    stage = tmp_path / "a.usda"
    stage.write_text("#usda 1.0\n")
    assert cli.main(["validate", str(stage)]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "internal error" not in err and "Traceback" not in err
