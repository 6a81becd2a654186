"""The USD boundary (issue 28): pxr is imported under ``blendsynth.stage`` only; the numerics run without it."""

from __future__ import annotations

import pytest

import os
import subprocess
import sys

from import_scan import importers
from usd_helpers import ROOT

PACKAGE = os.path.join(ROOT, "src", "blendsynth")

WITHOUT_PXR = r"""
import sys

class NoUSD:
    def find_spec(self, name, path=None, target=None):
        if name == "pxr" or name.startswith("pxr."):
            raise ImportError("pxr is blocked in this test")

sys.meta_path.insert(0, NoUSD())
import numpy as np
import blendsynth
from blendsynth import CharacterSet, Expression, SynthOptions, Synthesizer, Topology, compose
from blendsynth.geometry import bp, candidates, integrate, simplex  # noqa: F401

n = 12  # a 12 x 12 grid of quads, four characters of other proportions, one expression
faces = [[r * n + c, r * n + c + 1, (r + 1) * n + c + 1, (r + 1) * n + c] for r in range(n - 1) for c in range(n - 1)]
topo = Topology.from_faces([4] * len(faces), np.ravel(faces), n * n)
base = np.stack(np.meshgrid(np.arange(n), np.arange(n)), -1).reshape(-1, 2).astype(float)
rng = np.random.default_rng(0)
neutrals = [np.c_[base * (1 + 0.1 * k), 0.2 * np.sin(base[:, :1] * (k + 1) / 3)] + rng.normal(0, 0.01, (n * n, 3)) for k in range(4)]
chars = CharacterSet.build(["a", "b", "c", "d"], neutrals, topo)
comp = compose(chars, neutrals[2], SynthOptions(set_size=2, samples=50))
smile = Expression("smile", {nm: np.full((n * n, 3), 0.1) for nm in chars.names})
synth = Synthesizer(chars, comp, neutrals[2])
neutral = synth.neutral()
shapes = list(synth.expressions([smile]))
assert np.abs(neutral - neutrals[2]).max() < 1e-6, np.abs(neutral - neutrals[2]).max()  # a training character comes back
assert "pxr" not in sys.modules
try:
    import blendsynth.stage  # noqa: F401
except ImportError:
    print("ok")
"""


@pytest.mark.slow  # a command in a subprocess (its start-up is most of it)
def test_the_numerics_import_and_run_with_pxr_blocked():
    res = subprocess.run([sys.executable, "-c", WITHOUT_PXR], capture_output=True, text=True, cwd="/")
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


@pytest.mark.slow  # reads every module of the package
def test_no_module_outside_the_stage_package_imports_pxr():
    offenders = importers(PACKAGE, "stage", lambda n: n == "pxr" or n.startswith("pxr."))
    assert not offenders, offenders
