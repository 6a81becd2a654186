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
exit 0
"""


def source_env(checkout, bin_dir):
    env = dict(os.environ, PATH=f"{bin_dir}:/usr/bin:/bin")
    return subprocess.run(["bash", "-c", "source scripts/env.sh && echo ok"], cwd=checkout, capture_output=True, text=True, env=env)


def test_the_first_run_says_it_sets_up_the_venv_and_later_runs_say_nothing(tmp_path):
    checkout = tmp_path / "checkout"
    (checkout / "scripts").mkdir(parents=True)
    shutil.copy(os.path.join(ROOT, "scripts", "env.sh"), checkout / "scripts" / "env.sh")
    (checkout / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "python3").write_text(FAKE_PYTHON)
    (bin_dir / "python3").chmod(0o755)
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
