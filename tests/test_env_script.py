"""scripts/env.sh: the first run, which installs for minutes, says so in one line; later runs say nothing."""

from __future__ import annotations

import os
import shutil
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: Stands in for python3 (``-m venv DIR`` makes DIR/bin/python) and for the venv's python (pip succeeds).
FAKE_PYTHON = """#!/bin/sh
if [ "$1" = "-m" ] && [ "$2" = "venv" ]; then
    mkdir -p "$3/bin" && cp "$0" "$3/bin/python" && exit 0
fi
echo "$*" >> "$(dirname "$0")/../pip.log"
exit 0
"""


def source_env(checkout, bin_dir, extras=None):
    env = dict(os.environ, PATH=f"{bin_dir}:/usr/bin:/bin")
    env.pop("BLENDSYNTH_EXTRAS", None)
    if extras is not None:
        env["BLENDSYNTH_EXTRAS"] = extras
    return subprocess.run(["bash", "-c", "source scripts/env.sh && echo ok"], cwd=checkout, capture_output=True, text=True, env=env)


def fake_checkout(tmp_path):
    """A checkout with scripts/env.sh and a pyproject.toml, and a bin folder whose python3 stands in for the real one."""
    checkout = tmp_path / "checkout"
    (checkout / "scripts").mkdir(parents=True)
    shutil.copy(os.path.join(ROOT, "scripts", "env.sh"), checkout / "scripts" / "env.sh")
    (checkout / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "python3").write_text(FAKE_PYTHON)
    (bin_dir / "python3").chmod(0o755)
    return checkout, bin_dir


def installs(checkout):
    """The extras each `pip install -e` so far installed, in order."""
    log = checkout / ".venv" / "pip.log"
    lines = log.read_text().splitlines() if log.exists() else []
    return [line.split("[", 1)[1].rstrip("]") for line in lines if line.startswith("-m pip install -e")]


def test_the_first_run_says_it_sets_up_the_venv_and_later_runs_say_nothing(tmp_path):
    checkout, bin_dir = fake_checkout(tmp_path)
    first = source_env(checkout, bin_dir)
    assert first.returncode == 0 and first.stdout == "ok\n", first.stderr
    assert first.stderr.splitlines() == ["blendsynth: setting up .venv (first run only, a few minutes) ..."]
    again = source_env(checkout, bin_dir)
    assert again.returncode == 0 and again.stdout == "ok\n" and again.stderr == ""
    (checkout / "pyproject.toml").write_text("[project]\nname = 'y'\n")
    changed = source_env(checkout, bin_dir)
    assert changed.returncode == 0 and changed.stderr.splitlines() == [
        "blendsynth: updating .venv (pyproject.toml, a C kernel or the extras changed, a few minutes) ..."
    ]
    kernel = checkout / "src" / "blendsynth" / "geometry" / "_k.c"  # a kernel's source changed: rebuilt, not left stale
    kernel.parent.mkdir(parents=True)
    kernel.write_text("/* v1 */\n")
    assert "updating .venv" in source_env(checkout, bin_dir).stderr
    assert source_env(checkout, bin_dir).stderr == ""
    kernel.write_text("/* v2 */\n")
    assert "updating .venv" in source_env(checkout, bin_dir).stderr


def test_extras_already_installed_in_any_order_install_nothing_and_new_ones_install_once(tmp_path):
    """scripts/test.sh wants test,pyblish,batch,blender and scripts/demo.sh test,pyblish,batch: switching
    between the README's two commands must not reinstall each time."""
    checkout, bin_dir = fake_checkout(tmp_path)
    assert source_env(checkout, bin_dir, "test,pyblish,batch,blender").returncode == 0
    assert installs(checkout) == ["batch,blender,pyblish,test"]
    for wanted in ("test,pyblish,batch", "blender,batch,test,pyblish", "pyblish", "test,pyblish,batch,blender"):
        again = source_env(checkout, bin_dir, wanted)
        assert again.returncode == 0 and again.stderr == "", (wanted, again.stderr)
    assert source_env(checkout, bin_dir).stderr == ""  # the default extras: a subset too
    assert installs(checkout) == ["batch,blender,pyblish,test"]
    more = source_env(checkout, bin_dir, "test,docs")  # one not installed: installed with those already there
    assert "updating .venv" in more.stderr
    assert installs(checkout) == ["batch,blender,pyblish,test", "batch,blender,docs,pyblish,test"]
    assert source_env(checkout, bin_dir, "docs,blender").stderr == ""
    (checkout / "pyproject.toml").write_text("[project]\nname = 'y'\n")  # the sources changed: all reinstalled
    assert "updating .venv" in source_env(checkout, bin_dir, "test").stderr
    assert installs(checkout)[-1] == "batch,blender,docs,pyblish,test"
    assert source_env(checkout, bin_dir, "test").stderr == ""
