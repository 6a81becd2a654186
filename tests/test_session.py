"""blendsynth.Session: the training set read once, sculpts re-solved warm, the asset written as synth writes it."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
from pxr import Usd, UsdGeom, Vt

from blendsynth import Session, SynthOptions, Synthesizer, compose
from blendsynth.errors import BlendsynthError
from usd_helpers import SAMPLES, run_cli

TRAINING = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Cleo", "Dov", "Esme")]
SCULPT = os.path.join(SAMPLES, "sculpt.usdc")


def mesh_points(path):
    stage = Usd.Stage.Open(path)
    mesh = next(UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    return np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)


def set_points(path, points):
    stage = Usd.Stage.Open(path)
    mesh = next(UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    stage.GetRootLayer().Save()


def nose_edit(points, amount=0.02):
    diag = np.linalg.norm(np.ptp(points, axis=0))
    front = points[:, 2] > np.quantile(points[:, 2], 0.97)
    centre = points[front].mean(axis=0)
    r = np.linalg.norm(points - centre, axis=1) / (0.08 * diag)
    bump = amount * diag * np.clip(1 - r**2, 0, None) ** 2
    return points + bump[:, None] * np.array([0.0, 0.0, 1.0]), r < 1


@pytest.fixture(scope="module")
def session():
    return Session(SCULPT, TRAINING)


@pytest.mark.kernels
@pytest.mark.slow
def test_a_cold_solve_is_what_synth_gives(session, tmp_path):
    res = session.solve(warm=False)
    chars = session.characters
    cold = compose(chars, res.sculpt, session.options)
    assert np.array_equal(res.composition.labels, cold.labels)
    assert np.array_equal(res.composition.weights, cold.weights)
    neutral = Synthesizer(chars, cold, res.sculpt, session.options).neutral()
    diag = np.linalg.norm(np.ptp(res.sculpt, axis=0))
    assert np.abs(res.neutral - neutral).max() <= 1e-9 * diag
    # and the asset it writes is the command's
    out = tmp_path / "Session.usdc"
    session.write(str(out))
    ref = tmp_path / "Synth.usdc"
    r = run_cli("synth", "--target", SCULPT, "--training", *TRAINING, "--output", str(ref), "--quiet")
    assert r.returncode == 0, r.stderr
    assert np.abs(mesh_points(str(out)) - mesh_points(str(ref))).max() <= 1e-6 * diag
    v = run_cli("validate", str(out))
    assert v.returncode == 0, v.stdout + v.stderr


@pytest.mark.kernels
def test_a_warm_local_edit_recomputes_only_what_it_touched(session):
    base = session.solve(warm=False)
    edited, near = nose_edit(base.sculpt)
    warm = session.solve(edited)
    rep = warm.composition.report
    assert rep.n_unary_solved < 0.5 * rep.n_samples  # only the samples the edit reached
    cold = compose(session.characters, edited, session.options)
    assert rep.bp_message_updates < cold.report.bp_message_updates
    # the labelling is as good as a cold one's (BP may reach another of equal energy)
    assert rep.bp_energy <= cold.report.bp_energy * (1 + 1e-3)
    # away from the edit the composition stays what it was
    far = ~near
    changed = (warm.composition.labels != base.composition.labels) & far
    assert changed.mean() < 0.02
    assert warm.changes, "the solve reports which characters gained or lost weight"
    # the neutral follows the edit: it moved where the sculpt moved, not elsewhere
    moved = np.linalg.norm(warm.neutral - base.neutral, axis=1)
    assert moved[near].max() > 10 * np.median(moved[far])


def test_warm_expressions_and_asset_are_complete(session, tmp_path):
    res = session.solve()
    shapes = list(session.expressions())
    assert [s.name for s in shapes] == session.inputs.expression_names
    assert all(np.isfinite(s.offsets).all() for s in shapes)
    out = tmp_path / "Warm.usdc"
    report = session.write(str(out))
    assert report.written.blend_shapes == len(shapes)
    diag = np.linalg.norm(np.ptp(res.sculpt, axis=0))
    assert np.abs(mesh_points(str(out)) - res.neutral).max() < 1e-5 * diag


def test_session_rereads_the_sculpt_from_disk_and_refuses_a_broken_one(tmp_path):
    sculpt = tmp_path / "sculpt.usdc"
    shutil.copy(SCULPT, sculpt)
    s = Session(str(sculpt), TRAINING)
    first = s.solve()
    edited, _ = nose_edit(first.sculpt)
    set_points(str(sculpt), edited)
    second = s.solve()
    assert np.abs(second.sculpt - edited.astype(np.float32)).max() == 0
    sculpt.write_bytes(b"PXR-USDC garbage, saved half-way")
    with pytest.raises(BlendsynthError, match="sculpt.usdc"):
        s.solve()
    with pytest.raises(BlendsynthError, match="points"):
        s.solve(np.zeros((10, 3)))
    assert s.result is second  # a failed solve leaves the last result


def test_session_needs_a_solve_before_expressions():
    s = Session(SCULPT, TRAINING[:2], SynthOptions(set_size=2))
    with pytest.raises(BlendsynthError, match="solve"):
        next(s.expressions())


@pytest.mark.kernels
@pytest.mark.slow
def test_a_warm_solve_of_a_new_sculpt_never_ends_above_its_cold_solve():
    """A warm start far from its sculpt reaches other local minima, some higher: a new sculpt
    (most costs changed, the frame found afresh) starts its labelling afresh."""
    session = Session(SCULPT, TRAINING)
    session.solve()
    rng = np.random.default_rng(5)
    chars = session.characters
    for _ in range(4):  # new sculpts: other blends of the characters moved elsewhere, a little noise
        mix = np.einsum("k,knc->nc", rng.dirichlet(np.ones(chars.n_characters)), chars.neutrals)
        sculpt = mix + 0.002 * np.ptp(mix) * rng.normal(size=mix.shape) + rng.normal(size=3)
        warm = session.solve(sculpt).composition.report
        cold = compose(chars, sculpt, session.options).report
        assert warm.n_unary_solved == warm.n_samples  # every cost re-fitted: the race ran
        assert warm.bp_start == "cold"
        assert warm.bp_energy <= cold.bp_energy * (1 + 1e-12), (warm.bp_energy, cold.bp_energy)


@pytest.mark.kernels
@pytest.mark.slow
def test_solve_exact_writes_the_bytes_synth_writes(tmp_path):
    sculpt = tmp_path / "sculpt.usdc"
    shutil.copy(SCULPT, sculpt)
    session = Session(str(sculpt), TRAINING)
    base = session.solve().sculpt
    session.solve(nose_edit(base, -0.03)[0])  # warm solves in between
    set_points(str(sculpt), nose_edit(base, 0.03)[0])
    session.solve()
    exact = session.solve_exact()
    assert exact.exact
    rep = session.write(str(tmp_path / "a" / "New.usdc"))
    assert rep.solve == "exact"
    r = run_cli("synth", "--target", str(sculpt), "--training", *TRAINING, "--output", str(tmp_path / "b" / "New.usdc"), "--quiet")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "a" / "New.usdc").read_bytes() == (tmp_path / "b" / "New.usdc").read_bytes()


@pytest.mark.slow  # two solves of a warm session: near a second of CPU on the numpy path
@pytest.mark.kernels
def test_a_deferred_residual_belongs_to_its_own_composition():
    from blendsynth.compose import Composer

    session = Session(SCULPT, TRAINING)
    chars = session.characters
    composer = Composer(chars, SynthOptions())
    base = session.solve().sculpt
    first = composer.compose(base, residual=False)
    composer.compose(nose_edit(base, 0.05)[0], residual=False)  # another sculpt composed since
    assert np.array_equal(composer.residual_of(first), compose(chars, base, SynthOptions()).residual)


@pytest.mark.slow  # a quick and an exact solve of the sample stages
@pytest.mark.kernels
def test_a_quick_solve_that_refits_most_samples_is_the_exact_labelling():
    """A broad edit (or a new sculpt) re-fits most samples anyway: its quick solve takes the frame
    a cold solve finds, not the last one, and starts BP afresh, so its labelling and energy are the
    exact ones. (Here the last frame is a fixed point of the refinement 0.15 away from the one a
    cold solve converges to: kept, the quick labels differed from the exact ones everywhere.)"""
    import procedural
    from blendsynth.compose import Composer

    layout = procedural.face_layout(40, 40, eyeballs=True, sphere_res=8)
    params = procedural.random_params(10, seed=3)
    chars, _ = procedural.character_family(layout, params)
    rng = np.random.default_rng(5)
    base = np.einsum("k,knc->nc", rng.dirichlet(np.ones(10)), chars.neutrals) + 0.01 * rng.normal(size=chars.neutrals.shape[1:])
    diag = np.linalg.norm(np.ptp(base, axis=0))
    broad = base.copy()
    broad[:, 0] += 0.01 * diag * np.sin(np.pi * (base[:, 0] - base[:, 0].mean()) / np.ptp(base[:, 0]))
    composer = Composer(chars, SynthOptions())
    composer.compose(base)
    quick = composer.compose(broad, warm=True)
    exact = compose(chars, broad, SynthOptions())
    rep = quick.report
    assert rep.frame_shift is not None and rep.n_unary_solved > 0.5 * rep.n_samples and rep.bp_start == "cold"
    assert rep.frame_shift == exact.report.frame_shift
    assert rep.bp_energy == exact.report.bp_energy
    assert np.array_equal(quick.labels, exact.labels)
