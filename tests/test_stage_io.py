"""Reading and writing USD: the real command end to end, round trips, readers on real assets."""

import json
import os

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel, UsdValidation, Vt

import procedural
from blendsynth.stage.read import CharacterSource
from blendsynth.stage.refs import StageRef

from usd_helpers import SAMPLES, SHARED, deformed, one_mesh_stage, run_cli, write_character

TRAINING = [os.path.join(SAMPLES, f"{n}.usdc") for n in ("Ada", "Bram", "Cleo", "Dov", "Esme")]
SCULPT = os.path.join(SAMPLES, "sculpt.usdc")


def validation_errors(stage):
    ctx = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    return [e.GetMessage() for e in ctx.Validate(stage)]


@pytest.fixture(scope="module")
def sample_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    res = run_cli(
        "synth", "--target", SCULPT, "--training", *TRAINING, "--output", str(out / "New.usdc"), "--report", str(out / "report.json")
    )
    return res, out


@pytest.mark.slow
def test_synth_on_the_sample_stages_writes_a_clean_usdskel_asset(sample_result):
    res, out = sample_result
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(out / "New.usdc"))
    assert validation_errors(stage) == []
    root = stage.GetDefaultPrim()
    assert root.GetName() == "New" and root.IsA(UsdSkel.Root) and Usd.ModelAPI(root).GetKind() == "component"
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and stage.HasAuthoredMetadata("metersPerUnit")
    mesh = stage.GetPrimAtPath("/New/Face")
    binding = UsdSkel.BindingAPI(mesh)
    names = list(binding.GetBlendShapesAttr().Get())
    assert names == ["jawOpen", "eyeBlink_L", "eyeBlink_R", "mouthSmile_L", "browInnerUp_L"]
    jaw = UsdSkel.BlendShape(stage.GetPrimAtPath("/New/Face/jawOpen"))
    assert [(ib.GetAttr().GetBaseName(), ib.GetWeight()) for ib in jaw.GetInbetweens()] == [("half", 0.5)]
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/New/Skel/Anim"))
    assert list(anim.GetBlendShapesAttr().Get()) == names
    assert stage.GetEndTimeCode() == 10 * len(names)
    peak = np.asarray(anim.GetBlendShapeWeightsAttr().Get(5.0))
    assert peak[0] == 1.0 and np.all(peak[1:] == 0)


def test_result_primvars_have_the_right_sizes_and_convex_weights(sample_result):
    _, out = sample_result
    stage = Usd.Stage.Open(str(out / "New.usdc"))
    mesh = stage.GetPrimAtPath("/New/Face")
    n = len(UsdGeom.Mesh(mesh).GetPointsAttr().Get())
    pvs = UsdGeom.PrimvarsAPI(mesh)
    chars = list(mesh.GetAttribute("blendsynth:characters").Get())
    assert chars == ["Ada", "Bram", "Cleo", "Dov", "Esme"]
    w_pv = pvs.GetPrimvar("blendsynth:weights")
    assert w_pv.GetInterpolation() == "vertex" and w_pv.GetElementSize() == 5
    w = np.asarray(w_pv.Get()).reshape(n, 5)
    assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1, atol=1e-5)
    for j, c in enumerate(chars):
        assert np.allclose(np.asarray(pvs.GetPrimvar(f"blendsynth:weight:{c}").Get()), w[:, j])
    labels = np.asarray(pvs.GetPrimvar("blendsynth:label").Get())
    sets = np.asarray(mesh.GetAttribute("blendsynth:labelSets").Get()).reshape(-1, mesh.GetAttribute("blendsynth:setSize").Get())
    assert labels.shape == (n,) and labels.max() < len(sets) and sets.shape == (10, 3)
    assert len(pvs.GetPrimvar("blendsynth:residual").Get()) == n
    assert len(pvs.GetPrimvar("displayColor").Get()) == n
    assert pvs.GetPrimvar("st").GetInterpolation() == "vertex"  # carried from the training character
    data = stage.GetRootLayer().customLayerData["blendsynth"]
    assert data["parameters"]["set_size"] == 3
    # anchored to the result's folder: resolved there, they are the training stages
    assert [os.path.normpath(os.path.join(str(out), t)) for t in data["inputs"]["training"]] == TRAINING


def test_report_json_says_what_happened(sample_result):
    res, out = sample_result
    report = json.loads((out / "report.json").read_text())
    assert report["output"].endswith("New.usdc")
    assert set(report["timings"]) >= {"read", "compose", "synthesize", "write", "total"}
    assert report["solver"]["energies"] and report["parameters"]["descriptor"] == "edges"
    assert any("missing from Dov" in w for w in report["warnings"])  # Dov has no jawOpen inbetween
    assert "missing from Dov" in res.stderr


@pytest.mark.kernels
@pytest.mark.slow
def test_target_equal_to_a_training_character_round_trips(tmp_path):
    out = tmp_path / "AdaAgain.usda"
    res = run_cli("synth", "--target", TRAINING[0], "--training", *TRAINING, "--output", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    got = Usd.Stage.Open(str(out))
    ada = Usd.Stage.Open(TRAINING[0])
    names = list(UsdSkel.BindingAPI(ada.GetPrimAtPath("/Ada/Face")).GetBlendShapesAttr().Get())
    base = np.asarray(UsdGeom.Mesh(ada.GetPrimAtPath("/Ada/Face")).GetPointsAttr().Get(), dtype=np.float64)
    mine = np.asarray(UsdGeom.Mesh(got.GetPrimAtPath("/AdaAgain/Face")).GetPointsAttr().Get(), dtype=np.float64)
    scale = np.ptp(base, axis=0).max()
    assert np.abs(mine - base).max() < 1e-5 * scale
    for name in names:
        for w in (1.0, 0.5, 0.25):
            want = deformed(ada, "/Ada/Face", {name: w})
            have = deformed(got, "/AdaAgain/Face", {name: w})
            assert np.abs(want - have).max() < 1e-5 * scale, (name, w)


@pytest.mark.slow
def test_multi_mesh_characters_with_transforms_and_plain_mesh_expressions(tmp_path):
    layout = procedural.face_layout(14, 14, eyeballs=True, sphere_res=5)
    params = procedural.random_params(3, seed=5)
    chars, expressions = procedural.character_family(layout, params)
    paths = []
    for k, name in enumerate(chars.names):
        p = str(tmp_path / f"{name}.usda")
        write_character(p, name, layout, chars.neutrals[k], expressions, plain=(k == 1), translate_eyes=(0.0, 0.5, 0.2) if k == 2 else None)
        paths.append(p)
    out = tmp_path / "New.usda"
    res = run_cli("synth", "--target", paths[2], "--training", *paths, "--output", str(out), "--set-size", "2")
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(out))
    assert validation_errors(stage) == []
    face = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/New/Geo/Face")).GetPointsAttr().Get())
    eyes = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/New/Geo/Eyes")).GetPointsAttr().Get())
    n_face = len(layout.uv)
    assert np.allclose(face, chars.neutrals[2][:n_face], atol=1e-4)
    assert np.allclose(eyes, chars.neutrals[2][n_face:], atol=1e-4)  # eyes in root space, transform applied
    # lookLeft only moves the eyes, so only the Eyes mesh carries it
    assert "lookLeft" in UsdSkel.BindingAPI(stage.GetPrimAtPath("/New/Geo/Eyes")).GetBlendShapesAttr().Get()
    assert "lookLeft" not in UsdSkel.BindingAPI(stage.GetPrimAtPath("/New/Geo/Face")).GetBlendShapesAttr().Get()
    smile = chars.neutrals[2][:n_face] + next(e for e in expressions if e.name == "smile").offsets["char2"][:n_face]
    assert np.allclose(deformed(stage, "/New/Geo/Face", {"smile": 1.0}), smile, atol=1e-4)


@pytest.mark.skipif(not os.path.isdir(SHARED), reason="needs ../shared/data/openusd_skel beside the checkout")
def test_reader_matches_usdskel_on_openusds_own_blend_shape_asset():
    """The plane of OpenUSD's test asset, as a character: offsets, sparse indices and
    inbetweens (weights 0.5, 1.5, -0.499) must be what UsdSkel itself computes."""
    path = os.path.join(SHARED, "data", "openusd_skel", "blendshapes.usda")
    src = CharacterSource(StageRef.parse(path), Usd.TimeCode.Default(), "character")
    src.find_meshes()
    assert [m.rel_path for m in src.meshes] == ["Mesh"]
    assert src.up_axis == "Z" and src.meters_per_unit == 0.01  # unauthored: the fallback
    found = src.find_expressions()
    assert list(found) == ["targetA", "targetB", "targetC", "targetD", "targetE", "targetF"]
    assert found["targetF"]["Mesh"].inbetweens == {"targetF_negative0point499": pytest.approx(-0.499)}
    stage = Usd.Stage.Open(path)
    base = src.meshes[0].points
    for name, per_mesh in found.items():
        offsets, ibs = src.read_shape(src.meshes[0], per_mesh["Mesh"], name)
        assert np.allclose(base + offsets, deformed(stage, "/TestPlane/Mesh", {name: 1.0}), atol=1e-5)
        for ib, w in per_mesh["Mesh"].inbetweens.items():
            assert np.allclose(base + ibs[ib], deformed(stage, "/TestPlane/Mesh", {name: w}), atol=1e-4)


def time_sampled_case(tmp_path):
    layout = procedural.face_layout(8, 8, eyeballs=False)
    chars, _ = procedural.character_family(layout, procedural.random_params(2, seed=1))
    topo = layout.topology
    target = one_mesh_stage(tmp_path / "anim.usda", "Anim", topo, {1.0: chars.neutrals[1], 2.0: chars.neutrals[0]})
    training = [one_mesh_stage(tmp_path / f"{n}.usda", n, topo, {None: chars.neutrals[k]}) for k, n in enumerate("BC")]
    return target, training


@pytest.mark.slow
def test_time_sampled_points_need_a_time(tmp_path):
    target, training = time_sampled_case(tmp_path)
    res = run_cli("synth", "--target", target, "--training", *training, "--output", str(tmp_path / "o.usdc"))
    assert res.returncode == 1
    assert "points are only time-sampled (frames 1 to 2); pass --time FRAME" in res.stderr


@pytest.mark.slow
def test_time_sampled_points_are_read_at_the_time_asked(tmp_path):
    target, training = time_sampled_case(tmp_path)
    out = tmp_path / "o.usda"
    res = run_cli("synth", "--target", target, "--training", *training, "--output", str(out), "--time", "2", "--set-size", "1", "--quiet")
    assert res.returncode == 0, res.stderr
    got = Usd.Stage.Open(str(out))
    w = np.asarray(UsdGeom.PrimvarsAPI(got.GetPrimAtPath("/o/Face")).GetPrimvar("blendsynth:weights").Get()).reshape(-1, 2)
    assert np.allclose(w[:, 0], 1)  # frame 2 is character B's shape


@pytest.mark.slow
def test_a_target_mesh_without_counterpart_is_named(tmp_path):
    layout = procedural.face_layout(10, 10, eyeballs=True, sphere_res=4)
    chars, exprs = procedural.character_family(layout, procedural.random_params(2, seed=3))
    paths = [write_character(str(tmp_path / f"{n}.usda"), n, layout, chars.neutrals[k], exprs) for k, n in enumerate(chars.names)]
    stage = Usd.Stage.Open(paths[0])
    extra = UsdGeom.Mesh.Define(stage, "/char0/Geo/Teeth")
    extra.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0), (0, 1, 0)]))
    extra.CreateFaceVertexCountsAttr(Vt.IntArray([3]))
    extra.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2]))
    stage.GetRootLayer().Export(str(tmp_path / "target.usda"))
    res = run_cli("synth", "--target", str(tmp_path / "target.usda"), "--training", *paths, "--output", str(tmp_path / "o.usdc"), "--quiet")
    assert res.returncode == 1
    assert "the target has a Mesh 'Geo/Teeth' with no counterpart in 'char0'" in res.stderr


def test_indexed_face_varying_uvs_bake_per_corner(tmp_path):
    from blendsynth.stage.pictures import uv_layout
    from blendsynth.geometry.topology import Topology

    stage = Usd.Stage.CreateInMemory()
    mesh = UsdGeom.Mesh.Define(stage, "/M")
    topo = Topology.from_faces([4, 4], [0, 1, 4, 3, 1, 2, 5, 4], 6)
    pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
    pv.Set(Vt.Vec2fArray([(0, 0), (0.4, 0), (0.4, 1), (0, 1), (0.6, 0), (1, 0), (1, 1), (0.6, 1)]))
    pv.SetIndices(Vt.IntArray([0, 1, 2, 3, 4, 5, 6, 7]))
    layout = uv_layout(mesh.GetPrim(), topo, "test:/M")
    assert layout.uv.shape == (8, 2) and list(layout.vertex) == [0, 1, 4, 3, 1, 2, 5, 4]
    # vertex 1 sits on the seam: a UV point on each side (corners 1 and 4)
    assert np.allclose(layout.uv[[1, 4]], [[0.4, 0], [0.6, 0]])


def test_usdskel_itself_plays_every_expression_in_turn(sample_result):
    """UsdSkel.BakeSkinning (what renderers and usdview's skinning do) on the result:
    frame 0 is the neutral, each expression peaks at 5 + 10 j, the inbetween shows on the way."""
    from pxr import Gf

    _, out = sample_result
    src = Usd.Stage.Open(str(out / "New.usdc"))
    stage = Usd.Stage.CreateInMemory()
    stage.GetRootLayer().TransferContent(src.GetRootLayer())
    assert UsdSkel.BakeSkinning(Usd.PrimRange(stage.GetDefaultPrim()), Gf.Interval(0, 50))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/New/Face"))
    base = np.asarray(UsdGeom.Mesh(src.GetPrimAtPath("/New/Face")).GetPointsAttr().Get(), dtype=np.float64)
    assert np.abs(np.asarray(mesh.GetPointsAttr().Get(0)) - base).max() < 1e-5
    names = list(UsdSkel.BindingAPI(src.GetPrimAtPath("/New/Face")).GetBlendShapesAttr().Get())
    for j, name in enumerate(names):
        want = deformed(src, "/New/Face", {name: 1.0})
        assert np.abs(np.asarray(mesh.GetPointsAttr().Get(5 + 10 * j)) - want).max() < 1e-4, name
    ramp = deformed(src, "/New/Face", {"jawOpen": 0.4})  # frame 2 of the 0 -> 1 ramp: through the inbetween
    assert np.abs(np.asarray(mesh.GetPointsAttr().Get(2)) - ramp).max() < 1e-4
    assert not np.allclose(ramp, 0.6 * base + 0.4 * deformed(src, "/New/Face", {"jawOpen": 1.0}), atol=1e-3)


@pytest.mark.slow
def test_a_target_given_as_its_mesh_prim_matches_one_mesh_characters(tmp_path):
    out = tmp_path / "o.usdc"
    overlay = tmp_path / "over.usda"
    res = run_cli(
        "synth",
        "--target",
        f"{SCULPT}:/Sculpt/Face",
        "--training",
        *TRAINING[:3],
        "--output",
        str(out),
        "--overlay",
        str(overlay),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(out))
    assert stage.GetPrimAtPath("/o/Face").IsA(UsdGeom.Mesh)  # the training characters' layout
    over = Usd.Stage.Open(str(overlay))
    assert over.GetDefaultPrim().GetPath() == "/Sculpt" and over.GetPrimAtPath("/Sculpt/Face").HasAPI("BlendsynthResultAPI")


@pytest.mark.slow
def test_inbetweens_outside_zero_one_are_kept_and_played(tmp_path):
    from blendsynth import Expression, Inbetween

    layout = procedural.face_layout(10, 10, eyeballs=False)
    chars, exprs = procedural.character_family(layout, procedural.random_params(2, seed=6))
    jaw = exprs[0]
    over = Inbetween("over", 1.5, {c: 1.5 * o for c, o in jaw.offsets.items()})
    under = Inbetween("under", -0.5, {c: -0.5 * o for c, o in jaw.offsets.items()})
    shapes = [Expression("jawOpen", jaw.offsets, (under, over))]
    paths = [write_character(str(tmp_path / f"{n}.usda"), n, layout, chars.neutrals[k], shapes) for k, n in enumerate(chars.names)]
    out = tmp_path / "o.usda"
    res = run_cli("synth", "--target", paths[1], "--training", *paths, "--output", str(out), "--set-size", "1", "--quiet")
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(out))
    bs = UsdSkel.BlendShape(stage.GetPrimAtPath("/o/Geo/Face/jawOpen"))
    assert sorted(ib.GetWeight() for ib in bs.GetInbetweens()) == [-0.5, 1.5]
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/o/Skel/Anim")).GetBlendShapeWeightsAttr()
    values = [float(anim.Get(t)[0]) for t in anim.GetTimeSamples()]
    assert max(values) == 1.5 and min(values) == -0.5  # the timeline reaches both inbetweens
    base = chars.neutrals[1][: len(layout.uv)]
    assert np.allclose(deformed(stage, "/o/Geo/Face", {"jawOpen": 1.5}), base + 1.5 * jaw.offsets["char1"][: len(layout.uv)], atol=1e-4)


@pytest.mark.slow
def test_a_result_is_a_training_character_for_the_next_one(sample_result, tmp_path):
    """A result's Skeleton has no joints (blend shapes only): valid UsdSkel, so it trains like any character."""
    res, out = sample_result
    assert res.returncode == 0, res.stderr
    nxt = tmp_path / "Next.usdc"
    res = run_cli("synth", "--target", SCULPT, "--training", str(out / "New.usdc"), *TRAINING[:2], "--output", str(nxt), "--quiet")
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(nxt))
    assert list(stage.GetPrimAtPath("/Next/Face").GetAttribute("blendsynth:characters").Get()) == ["New", "Ada", "Bram"]
    names = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Next/Face")).GetBlendShapesAttr().Get()
    new = Usd.Stage.Open(str(out / "New.usdc"))
    first = UsdSkel.BindingAPI(new.GetPrimAtPath("/New/Face")).GetBlendShapesAttr().Get()
    assert list(names) == list(first)


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir(SHARED), reason="needs ../shared/data/openusd_skel beside the checkout")
def test_openusds_own_blend_shape_asset_trains_a_character(tmp_path):
    """A jointless Skeleton, sparse shapes, inbetweens at 0.5, 1.5 and -0.499, upAxis Z: as a training
    character beside a wider copy of itself; the result carries every shape and inbetween."""
    asset = os.path.join(SHARED, "data", "openusd_skel", "blendshapes.usda")
    source = Usd.Stage.Open(asset)
    base = np.asarray(UsdGeom.Mesh(source.GetPrimAtPath("/TestPlane/Mesh")).GetPointsAttr().Get())

    def wider(stage):
        UsdGeom.SetStageUpAxis(stage, "Z")
        mesh = stage.OverridePrim("/Wide/Mesh")
        mesh.CreateAttribute("points", Sdf.ValueTypeNames.Point3fArray).Set(
            Vt.Vec3fArray.FromNumpy((base * [1.3, 1, 1]).astype(np.float32))
        )

    from usd_helpers import referencing_stage

    wide = referencing_stage(tmp_path / "Wide.usda", "/Wide", asset, "/TestPlane", edit=wider)
    out = tmp_path / "Plane.usda"
    res = run_cli("synth", "--target", asset, "--training", asset, wide, "--output", str(out), "--set-size", "2", "--quiet")
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(out))
    assert validation_errors(stage) == []
    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    mesh = next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    names = list(UsdSkel.BindingAPI(mesh).GetBlendShapesAttr().Get())
    assert names == ["targetA", "targetB", "targetC", "targetD", "targetE", "targetF"]
    ibs = {
        ib.GetAttr().GetBaseName(): ib.GetWeight()
        for t in UsdSkel.BindingAPI(mesh).GetBlendShapeTargetsRel().GetTargets()
        for ib in UsdSkel.BlendShape(stage.GetPrimAtPath(t)).GetInbetweens()
    }
    assert ibs["targetF_negative0point499"] == pytest.approx(-0.499)
    # the sculpt is the asset itself: its own character (weight 1) and its own shapes come back
    w = np.asarray(UsdGeom.PrimvarsAPI(mesh).GetPrimvar("blendsynth:weights").Get()).reshape(-1, 2)
    assert np.allclose(w[:, 0], 1, atol=1e-3)
    assert np.allclose(
        deformed(stage, str(mesh.GetPath()), {"targetC": 1.0}), deformed(source, "/TestPlane/Mesh", {"targetC": 1.0}), atol=1e-3
    )


@pytest.mark.slow
def test_provenance_paths_are_anchored_to_the_file_that_holds_them(tmp_path):
    """Inputs typed relative to one working folder are found from any other: previews and overlay checks."""
    import shutil

    src = tmp_path / "work"
    src.mkdir()
    for p in TRAINING[:3] + [SCULPT]:
        shutil.copy(p, src)
    names = [os.path.basename(p) for p in TRAINING[:3]]
    res = run_cli(
        "synth",
        "--target",
        "sculpt.usdc",
        "--training",
        *names,
        "--output",
        "out/New.usdc",
        "--overlay",
        "layers/New_overlay.usda",
        "--quiet",
        cwd=src,
    )
    assert res.returncode == 0, res.stderr
    result = Usd.Stage.Open(str(src / "out" / "New.usdc"))
    prov = dict(result.GetRootLayer().customLayerData["blendsynth"])
    assert prov["inputs"]["target"] == "../sculpt.usdc" and prov["inputs"]["training"] == [f"../{n}" for n in names]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    pv = run_cli("preview", str(src / "out" / "New.usdc"), "--out", "pictures", cwd=elsewhere)
    assert pv.returncode == 0 and "not found" not in pv.stderr and "left out" not in pv.stderr, pv.stderr
    for cwd in (elsewhere, src, src / "out"):
        v = run_cli("validate", str(src / "layers" / "New_overlay.usda"), cwd=cwd)
        assert v.returncode == 0 and v.stdout.endswith("no problems found\n"), (cwd, v.stdout)


@pytest.mark.slow
def test_blendsynth_reads_crate_files_without_mapping_them(tmp_path):
    """Mapped, a crate file's pages count in the job's memory while it is open and a file changed in
    place under the mapping is a Bus error; blendsynth's own opens read them (a host's keep its choice)."""
    import shutil
    import subprocess
    import sys

    a, b = tmp_path / "mapped.usdc", tmp_path / "ours.usdc"
    shutil.copy(TRAINING[0], a)
    shutil.copy(TRAINING[0], b)
    code = (
        "import sys\n"
        "from pxr import Usd, UsdGeom\n"
        "from blendsynth.stage.files import open_stage\n"
        "host = Usd.Stage.Open(sys.argv[1])\n"
        "ours = open_stage(sys.argv[2])\n"
        "for s in (host, ours):\n"
        "    [UsdGeom.Mesh(p).GetPointsAttr().Get() for p in s.Traverse() if p.IsA(UsdGeom.Mesh)]\n"
        "maps = open('/proc/self/maps').read()\n"
        "print(sys.argv[1] in maps, sys.argv[2] in maps)\n"
    )
    res = subprocess.run([sys.executable, "-c", code, str(a), str(b)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["True", "False"]
