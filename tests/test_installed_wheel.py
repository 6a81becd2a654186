"""What users install: a regular wheel in a fresh virtual environment, used from outside the checkout.

The editable install the other tests use hides packaging mistakes (a package
left out of the wheel, schema files not shipped); this test builds the wheel
as a studio's package build does, installs it with the pyblish extra into a
new venv, imports every module of the installed package, checks the schemas
register, and runs the quick start and ``validate`` from a folder outside the
checkout.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import venv

import pytest

from usd_helpers import ROOT, SAMPLES

pytestmark = pytest.mark.slow  # every test here takes seconds: left out of the fast suite (`-m "not slow"`)

IMPORT_ALL = r"""
import importlib, pkgutil, sys
import blendsynth
assert blendsynth.__file__.startswith(sys.prefix), blendsynth.__file__
names = [m.name for m in pkgutil.walk_packages(blendsynth.__path__, "blendsynth.") if not m.name.endswith("__main__")]
for name in names:
    try:
        importlib.import_module(name)
    except ModuleNotFoundError as e:  # the Blender add-on's modules need bpy: Blender's, or blendsynth[blender]
        if e.name != "bpy" or not name.startswith("blendsynth.hosts.blender."):
            raise
from pxr import Usd
assert blendsynth.SCHEMAS_REGISTERED and Usd.SchemaRegistry().IsAppliedAPISchema("BlendsynthRecipeAPI")
from blendsynth.geometry import kernels
import importlib.resources
assert (importlib.resources.files("blendsynth") / "py.typed").is_file()  # PEP 561: users' type checkers read our types
assert "_pyramid_kernel" in kernels.NAMES  # (the images layer registers its kernel with the one switch)
if kernels.compiler_available():  # the compiled kernels are in the wheel (without a compiler: the numpy path only)
    for name in kernels.NAMES:
        assert kernels.built(name) is not None and kernels.built(name).__file__.startswith(sys.prefix), name
print(len(names))
"""


def clean_checkout(dest):
    """The checkout's files as a clean clone has them (tracked, plus new files git does not ignore), copied
    to ``dest``: a studio's build starts from a clone, and setuptools builds in the source folder, so a
    developer's stale ``build/`` (a module since moved, say) would otherwise reach the wheel."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT, capture_output=True)
    if listed.returncode != 0:  # not a git checkout: everything but what a build or a run leaves
        shutil.copytree(ROOT, dest, ignore=shutil.ignore_patterns("build", ".venv", "out", ".git", "*.so", "__pycache__", "*.egg-info"))
        return dest
    for name in filter(None, listed.stdout.decode().split("\0")):
        if os.path.isfile(os.path.join(ROOT, name)):
            os.makedirs(os.path.dirname(os.path.join(dest, name)), exist_ok=True)
            shutil.copy2(os.path.join(ROOT, name), os.path.join(dest, name))
    return dest


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    work = tmp_path_factory.mktemp("wheel")
    source = clean_checkout(work / "source")
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(work / "dist"), str(source)], capture_output=True, text=True
    )
    assert build.returncode == 0, build.stderr
    (wheel,) = [f for f in os.listdir(work / "dist") if f.endswith(".whl")]
    venv.EnvBuilder(with_pip=True).create(work / "venv")
    py = str(work / "venv" / "bin" / "python")
    inst = subprocess.run([py, "-m", "pip", "install", "-q", f"{work / 'dist' / wheel}[pyblish]"], capture_output=True, text=True)
    assert inst.returncode == 0, inst.stderr
    outside = work / "elsewhere"
    outside.mkdir()
    return py, outside


def test_the_wheel_holds_every_module_and_the_schemas(installed):
    py, outside = installed
    res = subprocess.run([py, "-c", IMPORT_ALL], capture_output=True, text=True, cwd=outside, env={"PATH": os.environ["PATH"]})
    assert res.returncode == 0, res.stderr
    assert int(res.stdout.strip()) >= 30


def test_the_quick_start_runs_from_outside_the_checkout(installed):
    py, outside = installed
    exe = os.path.join(os.path.dirname(py), "blendsynth")
    training = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Cleo", "Dov", "Esme")]
    env = {"PATH": os.environ["PATH"]}
    res = subprocess.run(
        [
            exe,
            "synth",
            "--target",
            os.path.join(SAMPLES, "sculpt.usdc"),
            "--training",
            *training,
            "--output",
            "out/NewCharacter.usdc",
            "--report",
            "out/NewCharacter.report.json",
            "--preview",
            "out/previews",
        ],
        capture_output=True,
        text=True,
        cwd=outside,
        env=env,
    )
    assert res.returncode == 0, res.stderr
    assert (outside / "out" / "NewCharacter.usdc").exists() and os.listdir(outside / "out" / "previews")
    res = subprocess.run([exe, "validate", "out/NewCharacter.usdc"], capture_output=True, text=True, cwd=outside, env=env)
    assert res.returncode == 0, res.stdout + res.stderr
