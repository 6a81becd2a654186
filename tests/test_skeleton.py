"""Skinned characters: the skeleton, its joints and the skin weights travel to the new character."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

from blendsynth.geometry.skeleton import (
    _mean_rotation,
    _quaternions,
    _rotation,
    blend_skin,
    dense_skin,
    local_from_bind,
    place_joints,
)

from usd_helpers import SAMPLES, run_cli

SKINNED = [os.path.join(SAMPLES, "skinned", f"{n}.usdc") for n in ("Ada", "Bram", "Cleo", "Dov", "Esme")]
SCULPT = os.path.join(SAMPLES, "sculpt.usdc")
JOINTS = ["Neck", "Neck/Head", "Neck/Head/Jaw", "Neck/Head/LeftEye", "Neck/Head/RightEye"]


# ----------------------------------------------------------------------------- numerics
def random_rotation(rng):
    q = rng.normal(size=4)
    return _rotation(q / np.linalg.norm(q))


def bind_from_local(rest: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Inverse of ``local_from_bind`` (parents come before children, as UsdSkel orders joints)."""
    bind = rest.copy()
    for j, p in enumerate(parents):
        if p >= 0:
            bind[j] = rest[j] @ bind[p]
    return bind


def test_quaternions_round_trip_and_the_mean_of_equal_rotations_is_exact():
    rng = np.random.default_rng(0)
    rots = np.stack([random_rotation(rng) for _ in range(20)])
    assert np.allclose(rots @ np.transpose(rots, (0, 2, 1)), np.eye(3), atol=1e-12)
    back = np.stack([_rotation(q) for q in _quaternions(rots)])
    assert np.allclose(back, rots, atol=1e-12)
    same = np.repeat(rots[:1], 4, axis=0)
    assert np.array_equal(_mean_rotation(same, np.array([0.1, 0.2, 0.3, 0.4])), rots[0])
    # halfway between two rotations about one axis is the half-angle rotation
    a = _rotation(np.array([np.cos(0.1), 0, 0, np.sin(0.1)]))
    b = _rotation(np.array([np.cos(0.3), 0, 0, np.sin(0.3)]))
    mid = _rotation(np.array([np.cos(0.2), 0, 0, np.sin(0.2)]))
    assert np.allclose(_mean_rotation(np.stack([a, b]), np.array([0.5, 0.5])), mid, atol=1e-12)


def test_rest_composed_along_the_hierarchy_is_the_bind():
    rng = np.random.default_rng(1)
    parents = np.array([-1, 0, 1, 1, 0])
    bind = np.repeat(np.eye(4)[None], 5, axis=0)
    for j in range(5):
        bind[j, :3, :3] = random_rotation(rng)
        bind[j, 3, :3] = rng.normal(size=3)
    assert np.allclose(bind_from_local(local_from_bind(bind, parents), parents), bind, atol=1e-12)


def test_blended_skin_is_capped_and_renormalised_and_a_shared_skin_is_kept():
    rng = np.random.default_rng(2)
    n, joints, k = 50, 6, 3
    skins = []
    for _ in range(k):
        idx = np.stack([rng.permutation(joints)[:2] for _ in range(n)])
        w = rng.dirichlet([1, 1], size=n)
        skins.append(dense_skin(idx, w, joints))
    skins = np.stack(skins)
    weights = rng.dirichlet(np.ones(k), size=n)
    idx, w = blend_skin(skins, weights, 2)
    assert idx.shape == (n, 2) and np.allclose(w.sum(axis=1), 1) and (w >= 0).all()
    blended = np.einsum("nk,knj->nj", weights, skins)
    assert np.array_equal(idx[:, 0], blended.argmax(axis=1))
    one = blend_skin(np.repeat(skins[:1], k, axis=0), weights, 2)
    assert np.allclose(dense_skin(*one, joints), skins[0])


def test_a_sculpt_equal_to_a_training_character_gets_its_skeleton_exactly():
    rng = np.random.default_rng(3)
    k, n, joints = 4, 300, 3
    base = rng.normal(size=(n, 3))
    neutrals = np.stack([base * rng.uniform(0.8, 1.2, size=3) + rng.normal(size=3) for _ in range(k)])
    bind = np.repeat(np.repeat(np.eye(4)[None, None], joints, axis=1), k, axis=0)
    for c in range(k):
        for j in range(joints):
            bind[c, j, :3, :3] = random_rotation(rng)
            bind[c, j, 3, :3] = neutrals[c, rng.integers(n)] + rng.normal(size=3) * 0.1
    skin = np.zeros((k, n, joints))
    skin[:, :, 0] = 1.0
    skin[:, :100, 1], skin[:, :100, 0] = 0.7, 0.3  # joint 2 skins nothing: anchored by nearest vertices
    weights = np.zeros((n, k))
    weights[:, 2] = 1.0
    placed = place_joints(neutrals, bind, np.array([-1, 0, 0]), skin, weights, neutrals[2])
    assert np.allclose(placed.bind, bind[2], atol=1e-9)
    assert np.allclose(placed.moved[:, 2], 0, atol=1e-9) and (placed.moved[:, [0, 1, 3]] > 0.01).all()
    # a translated character translates its joints; orientations stay
    moved = place_joints(neutrals, bind, np.array([-1, 0, 0]), skin, weights, neutrals[2] + np.array([5.0, -1.0, 2.0]))
    assert np.allclose(moved.bind[:, 3, :3], bind[2, :, 3, :3] + np.array([5.0, -1.0, 2.0]), atol=1e-9)
    assert np.allclose(moved.bind[:, :3, :3], bind[2, :, :3, :3], atol=1e-12)


# ----------------------------------------------------------------------------- stages
@pytest.fixture(scope="module")
def skinned_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("skinned") / "New.usdc"
    report = out.parent / "r.json"
    res = run_cli("synth", "--target", SCULPT, "--training", *SKINNED, "--output", str(out), "--report", str(report))
    assert res.returncode == 0, res.stderr
    return out, json.loads(report.read_text())


def training_joints(path):
    stage = Usd.Stage.Open(path)
    skel = UsdSkel.Skeleton(next(p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)))
    return np.array([np.array(m) for m in skel.GetBindTransformsAttr().Get()])


@pytest.mark.slow
def test_the_result_has_the_training_skeleton_placed_on_the_new_identity(skinned_result):
    out, report = skinned_result
    stage = Usd.Stage.Open(str(out))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/New/Skel"))
    assert list(skel.GetJointsAttr().Get()) == JOINTS
    bind = np.array([np.array(m) for m in skel.GetBindTransformsAttr().Get()])
    rest = np.array([np.array(m) for m in skel.GetRestTransformsAttr().Get()])
    parents = np.asarray(UsdSkel.Topology(skel.GetJointsAttr().Get()).GetParentIndices())
    assert np.allclose(bind_from_local(rest, parents), bind, atol=1e-9)
    training = np.stack([training_joints(p) for p in SKINNED])
    assert np.allclose(bind[:, :3, :3], np.eye(3))  # orientations kept (the samples' are the identity)
    for c in range(len(SKINNED)):  # neither copied from one character ...
        assert np.abs(bind[:, 3, :3] - training[c, :, 3, :3]).max() > 1e-3
    mean = training.mean(axis=0)  # ... nor the mean skeleton
    assert np.abs(bind[:, 3, :3] - mean[:, 3, :3]).max() > 1e-3
    rig = report["rig"]
    assert list(rig["joints"]) == JOINTS and rig["skin"] == "blended" and rig["influences"] == 2  # each sample rig fits its own head
    assert all(set(j["moved"]) == {"Ada", "Bram", "Cleo", "Dov", "Esme"} for j in rig["joints"].values())


def test_usdskel_skinning_reproduces_the_neutral_at_rest_and_the_jaw_moves_only_what_it_weights(skinned_result):
    out, _ = skinned_result
    src = Usd.Stage.Open(str(out))
    stage = Usd.Stage.CreateInMemory()
    stage.GetRootLayer().TransferContent(src.GetRootLayer())
    neutral = np.asarray(UsdGeom.Mesh(src.GetPrimAtPath("/New/Face")).GetPointsAttr().Get(), dtype=np.float64)
    binding = UsdSkel.BindingAPI(src.GetPrimAtPath("/New/Face"))
    idx = np.asarray(binding.GetJointIndicesPrimvar().Get()).reshape(-1, 2)
    w = np.asarray(binding.GetJointWeightsPrimvar().Get()).reshape(-1, 2)
    jaw_weight = np.where(idx == 2, w, 0).sum(axis=1)
    # rotate the jaw 20 degrees at frame 100, after every expression has played
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/New/Skel/Anim"))
    rest = UsdSkel.Skeleton(stage.GetPrimAtPath("/New/Skel")).GetRestTransformsAttr().Get()
    opened = Vt.Matrix4dArray(list(rest))
    opened[2] = Gf.Matrix4d(1.0).SetRotate(Gf.Rotation(Gf.Vec3d(1, 0, 0), 20.0)) * rest[2]
    anim.SetTransforms(rest, 99.0)  # time samples override the default (rest) value: hold rest until then
    anim.SetTransforms(opened, 100.0)
    anim.GetBlendShapeWeightsAttr().Set(Vt.FloatArray(len(anim.GetBlendShapesAttr().Get())), 100.0)
    assert UsdSkel.BakeSkinning(Usd.PrimRange(stage.GetDefaultPrim()), Gf.Interval(0, 100))
    baked = UsdGeom.Mesh(stage.GetPrimAtPath("/New/Face")).GetPointsAttr()
    assert np.abs(np.asarray(baked.Get(0)) - neutral).max() < 1e-4
    moved = np.linalg.norm(np.asarray(baked.Get(100)) - neutral, axis=1)
    assert moved[jaw_weight == 0].max() < 1e-4 and moved[jaw_weight > 0.5].min() > 0.01


@pytest.mark.slow
def test_validate_accepts_the_skinned_result(skinned_result):
    out, _ = skinned_result
    res = run_cli("validate", str(out))
    assert res.returncode == 0 and "no problems found" in res.stdout, res.stdout


@pytest.mark.slow
def test_a_training_character_as_the_sculpt_keeps_its_joints(tmp_path):
    out = tmp_path / "Ada.usdc"
    res = run_cli("synth", "--target", os.path.join(SAMPLES, "Ada.usdc"), "--training", *SKINNED[:3], "--output", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(out))
    bind = np.array([np.array(m) for m in UsdSkel.Skeleton(stage.GetPrimAtPath("/Ada/Skel")).GetBindTransformsAttr().Get()])
    assert np.allclose(bind, training_joints(SKINNED[0]), atol=1e-4)


@pytest.mark.slow
def test_skeletons_that_disagree_are_one_line_errors(tmp_path):
    bad = os.path.join(SAMPLES, "bad", "skeleton_mismatch.usdc")
    res = run_cli("synth", "--target", SCULPT, "--training", SKINNED[0], bad, "--output", str(tmp_path / "o.usdc"), "--quiet")
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert (
        len(lines) == 1
        and "the skeletons of 'Ada' and 'Bram' differ: joint 2 is 'Neck/Head/Jaw' in 'Ada' but 'Neck/Head/jaw' in 'Bram'" in lines[0]
    )
    res = run_cli(
        "synth", "--target", SCULPT, "--training", SKINNED[0], os.path.join(SAMPLES, "Bram.usdc"), "--output", str(tmp_path / "o.usdc")
    )
    assert res.returncode == 1 and "character 'Bram' has no Skeleton but 'Ada' has one" in res.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_inspect_reports_the_joints_of_a_result(skinned_result):
    out, _ = skinned_result
    res = run_cli("inspect", str(out), "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    joints = info["provenance"]["rig"]["joints"]
    assert list(joints) == JOINTS and all("moved" in j for j in joints.values())
    text = run_cli("inspect", str(out)).stdout
    assert "joint Neck/Head/Jaw" in text


@pytest.mark.slow
def test_a_geom_bind_transform_that_poses_the_mesh_elsewhere_is_used_with_a_note(tmp_path):
    """UsdSkel poses a skinned Mesh through geomBindTransform, not through the Mesh's own transform."""
    from usd_helpers import referencing_stage

    def moved_bind(stage):
        UsdSkel.BindingAPI(stage.GetPrimAtPath("/Bram/Face")).GetGeomBindTransformAttr().Set(
            Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(0, 0.5, 0))
        )

    paths = [
        referencing_stage(
            tmp_path / f"{name}.usda",
            f"/{name}",
            os.path.join(SAMPLES, "skinned", f"{name}.usdc"),
            f"/{name}",
            moved_bind if name == "Bram" else None,
        )
        for name in ("Ada", "Bram", "Cleo")
    ]
    out = tmp_path / "o.usdc"
    report = tmp_path / "r.json"
    res = run_cli("synth", "--target", SCULPT, "--training", *paths, "--output", str(out), "--report", str(report))
    assert res.returncode == 0, res.stderr
    notes = json.loads(report.read_text())["notes"]
    assert any("Bram.usda:/Bram/Face: its geomBindTransform poses it elsewhere than its transform" in n for n in notes), notes
