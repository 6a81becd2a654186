"""Characters as Blender's USD exporter writes them (issue 40 item 6, decision 021): every Mesh
with shape keys in a SkelRoot of its own with a one-joint Skeleton and a SkelAnimation for its
shape keys, everything under /root, metres, Z up. Such a character is one character of several
meshes; a Skeleton that deforms nothing is no rig, and a real rig beside it is kept."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

import procedural
from blender_helpers import avatar_files, export_avatars, inspect_in_blender, mesh_shapes, needs_bpy, run_bpy, step_json
from blendsynth.errors import StageError
from blendsynth.stage.read import CharacterSource
from blendsynth.stage.refs import StageRef
from blendsynth.stage.skin import deforms_nothing
from conftest import grid_points, grid_topology
from usd_helpers import run_cli


@pytest.fixture(scope="module")
def blender_avatars(tmp_path_factory):
    """Four avatars (head, teeth, two eyes, each with shape keys) and a sculpt, exported by Blender 4.2."""
    folder = tmp_path_factory.mktemp("blender_avatars")
    params = procedural.random_params(5, seed=3)
    training, sculpt = export_avatars(str(folder), params[:4], params[4])
    return folder, training, sculpt


@pytest.mark.slow
@needs_bpy
def test_blenders_export_of_a_four_mesh_avatar_has_a_skeleton_per_mesh(blender_avatars):
    """The fixture is what Blender writes (so the next test tests the real thing): four SkelRoots
    under /root, each with its own one-joint Skeleton and a SkelAnimation of its shape keys."""
    _, training, _ = blender_avatars
    stage = Usd.Stage.Open(training[0])
    assert stage.GetDefaultPrim().GetPath() == "/root"
    assert (UsdGeom.GetStageUpAxis(stage), UsdGeom.GetStageMetersPerUnit(stage)) == ("Z", 1.0)
    roots = sorted(str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdSkel.Root))
    assert roots == ["/root/EyeL", "/root/EyeR", "/root/Head", "/root/Teeth"]
    skels = [UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    assert len(skels) == 4 and all(list(s.GetJointsAttr().Get()) == ["joint1"] for s in skels)
    assert all(deforms_nothing(s) for s in skels)


@pytest.mark.slow
@needs_bpy
def test_a_character_blender_exported_as_four_skinned_meshes_synthesizes_validates_and_reimports(blender_avatars):
    """synth reads each export as one character of four meshes; the result (one SkelRoot, one
    Skeleton bound to every Mesh) passes validate, and Blender imports it back as the four
    objects with their shape keys, each point where the result has it."""
    folder, training, sculpt = blender_avatars
    out = folder / "out" / "New.usdc"
    res = run_cli("synth", "--target", sculpt, "--training", *training, "--output", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(out))
    meshes = {p.GetName(): p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)}
    assert sorted(meshes) == ["EyeL", "EyeR", "Head", "Teeth"]
    assert len([p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]) == 1
    assert list(stage.GetPrimAtPath("/New/Head/Head").GetAttribute("blendsynth:characters").Get()) == [f"avatar{k}" for k in range(4)]
    shapes = {name: sorted(UsdSkel.BindingAPI(p).GetBlendShapesAttr().Get()) for name, p in meshes.items()}
    assert shapes == {"EyeL": ["lookLeft"], "EyeR": ["lookLeft"], "Head": ["browRaise", "jawOpen", "smile"], "Teeth": ["jawOpen"]}
    valid = run_cli("validate", str(out))
    assert valid.returncode == 0, valid.stdout + valid.stderr

    seen = inspect_in_blender(str(out))["meshes"]
    assert {name: m["shape_keys"] for name, m in seen.items()} == {name: ["Basis", *keys] for name, keys in shapes.items()}
    cache = UsdGeom.XformCache()
    for name, prim in meshes.items():
        local = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(), dtype=np.float64)
        m = np.asarray(cache.GetLocalToWorldTransform(prim))
        want = local @ m[:3, :3] + m[3, :3]
        diagonal = float(np.linalg.norm(np.ptp(want, axis=0)))
        assert np.abs(np.asarray(seen[name]["points"]) - want).max() < 1e-6 * max(diagonal, 1e-3), name


@pytest.mark.slow
@needs_bpy
def test_a_collection_of_multi_mesh_avatars_synthesizes_in_blender_as_the_command_line_does(tmp_path):
    """The panel's collection mode: each child collection one avatar (Head, Teeth, EyeL, EyeR; in
    one Blender file they are Head, Head.001, ...), the sculpt four meshes under an Empty. The
    result's meshes equal `blendsynth synth` of the stages the add-on wrote, to 1e-6 of the
    diagonal, and a second Synthesize updates them in place."""
    params = procedural.random_params(5, seed=3)
    characters, sculpt = avatar_files(str(tmp_path), params[:4], params[4])
    (tmp_path / "job").mkdir()
    spec = {"characters": characters, "sculpt": sculpt, "job_folder": str(tmp_path / "job"), "npz": str(tmp_path / "result.npz")}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    seen = step_json(run_bpy("collection", str(tmp_path / "spec.json")), "BLENDSYNTH_COLLECTION")
    first, second = seen["runs"]
    assert first == second and first["result"] == "Sculpt_blendsynth"

    out = tmp_path / "cli" / "New.usdc"
    job = seen["job"]
    assert [os.path.basename(t) for t in job["training"]] == [f"avatar{k}.usdc" for k in range(4)]
    res = run_cli("synth", "--target", job["target"], "--training", *job["training"], "--output", str(out), "--convert-units", "--quiet")
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(out))
    keys = dict(np.load(spec["npz"]))
    assert sorted({k.split(":")[0] for k in keys}) == ["EyeL", "EyeR", "Head", "Teeth"]
    assert list(stage.GetPrimAtPath("/New/Head").GetAttribute("blendsynth:characters").Get()) == [f"avatar{k}" for k in range(4)]
    everything = np.concatenate([keys[k] for k in keys if k.endswith(":Basis")])
    diagonal = float(np.linalg.norm(np.ptp(everything, axis=0)))
    for name in ("EyeL", "EyeR", "Head", "Teeth"):
        neutral, offsets = mesh_shapes(stage, stage.GetPrimAtPath(f"/New/{name}"))
        assert np.abs(keys[f"{name}:Basis"] - neutral).max() < 1e-6 * diagonal, name
        assert sorted(k.split(":")[1] for k in keys if k.startswith(f"{name}:")) == sorted(["Basis", *offsets])
        for shape, off in offsets.items():
            assert np.abs(keys[f"{name}:{shape}"] - keys[f"{name}:Basis"] - off).max() < 1e-6 * diagonal, (name, shape)
    # live on the same scene updates the four meshes in place with the same exact answer
    assert seen["live_done"] and seen["live_objects_same"] and seen["live_keys_same"]
    assert seen["live_largest_difference"] < 1e-6 * diagonal


@pytest.fixture(scope="module")
def rigged_avatars(tmp_path_factory):
    """Three avatars of different proportions, each skinned to one armature (Neck > Head > Jaw,
    EyeL, EyeR: every object parented to it, with an Armature modifier and vertex groups), and an
    unrigged sculpt, built and exported by Blender 4.2; the characters' files alone in ``lib/``."""
    folder = tmp_path_factory.mktemp("rigged_avatars")
    params = procedural.random_params(4, seed=5)
    training, sculpt = export_avatars(str(folder), params[:3], params[3], rigged=True)
    (folder / "lib").mkdir()
    for path in training:
        os.link(path, folder / "lib" / os.path.basename(path))
    return folder, training, sculpt


def _skeleton_of(stage) -> tuple[list[str], dict[str, np.ndarray]]:
    """(joint names as Blender names bones, {name: (3,) bind position}) of a result's one Skeleton."""
    (skel,) = [UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    names = [str(j).rsplit("/", 1)[-1] for j in skel.GetJointsAttr().Get()]
    return names, {n: np.array(m.ExtractTranslation()) for n, m in zip(names, skel.GetBindTransformsAttr().Get())}


def _dense_weights(mesh, joints: int) -> np.ndarray:
    """(n, joints) a skinned Mesh's weights, by joint."""
    binding = UsdSkel.BindingAPI(mesh)
    size = binding.GetJointIndicesPrimvar().GetElementSize()
    idx = np.asarray(binding.GetJointIndicesPrimvar().Get()).reshape(-1, size)
    w = np.asarray(binding.GetJointWeightsPrimvar().Get()).reshape(-1, size)
    dense = np.zeros((len(idx), joints))
    np.add.at(dense, (np.repeat(np.arange(len(idx)), size), idx.ravel()), w.ravel())
    return dense


@pytest.mark.slow
@needs_bpy
def test_avatars_blender_exported_skinned_to_one_armature_synthesize_one_rig_re_placed_for_every_mesh(rigged_avatars, tmp_path):
    """Blender writes the armature's SkelRoot holding every object (``Rig/Head/Head``) and its one
    Skeleton; the unrigged sculpt's meshes (``Head/Head``) match them by name. The result has one
    Skeleton of the five bones, placed for the sculpt (not any character's), bound to all four
    meshes with skin weights; it validates, and Blender imports it as one armature of five bones."""
    folder, training, sculpt = rigged_avatars
    stage = Usd.Stage.Open(training[0])
    assert sorted(str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdSkel.Root)) == ["/root/Rig"]
    out = tmp_path / "New.usdc"
    res = run_cli("synth", "--target", sculpt, "--training", *training, "--output", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    result = Usd.Stage.Open(str(out))
    names, joints = _skeleton_of(result)
    assert names == ["Neck", "Head", "Jaw", "EyeL", "EyeR"]
    meshes = {p.GetName(): p for p in result.Traverse() if p.IsA(UsdGeom.Mesh)}
    assert sorted(meshes) == ["EyeL", "EyeR", "Head", "Teeth"]
    skel_path = next(p.GetPath() for p in result.Traverse() if p.IsA(UsdSkel.Skeleton))
    for name, prim in meshes.items():
        assert UsdSkel.BindingAPI(prim).GetSkeletonRel().GetTargets() == [skel_path], name
        dense = _dense_weights(prim, len(names))
        assert np.allclose(dense.sum(axis=1), 1.0, atol=1e-6), name
    assert _dense_weights(meshes["Teeth"], 5)[:, names.index("Jaw")].min() > 0.999  # the teeth go with the jaw
    _, first = _skeleton_of(stage)
    assert min(np.abs(joints[j] - first[j]).max() for j in names) > 0  # re-placed, not avatar0's
    valid = run_cli("validate", str(out))
    assert valid.returncode == 0, valid.stdout + valid.stderr
    assert inspect_in_blender(str(out))["armatures"] == {"Skel": names}


@pytest.mark.slow
@needs_bpy
def test_synthesize_from_rigged_avatars_gives_one_armature_deforming_every_mesh_with_the_command_lines_joints_and_weights(
    rigged_avatars, tmp_path
):
    """The panel's flow, from the training folder of Blender's exports and from a collection of the
    avatars as Blender objects (each child collection an avatar and its armature), for a sculpt of
    four meshes under an Empty: the result holds one armature that deforms all four meshes, its
    bones start where `blendsynth synth` of the job's stages places the joints (1e-5 of the
    diagonal) and each mesh's vertex groups are its skin weights; a second Synthesize replaces the
    armature instead of adding one."""
    folder, _, sculpt = rigged_avatars
    (tmp_path / "job").mkdir()
    avatars = sorted(os.path.splitext(f)[0] for f in os.listdir(folder / "lib"))  # the same avatars, as Blender objects
    spec = {
        "training_dir": str(folder / "lib"),
        "characters": {k: str(folder / f"{k}.npz") for k in avatars},
        "sculpt": sculpt[: -len(".usdc")] + ".npz",
        "job_folder": str(tmp_path / "job"),
        "npz": str(tmp_path / "rigged.npz"),
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    seen = step_json(run_bpy("rigged", str(tmp_path / "spec.json")), "BLENDSYNTH_RIGGED")
    got = dict(np.load(spec["npz"]))
    for mode in ("folder", "collection"):
        first, second = seen[mode]["runs"]
        rigs = set(first["armatures"]) - {"Rig", "Rig.001", "Rig.002"}  # the collection's own armatures stay
        assert len(rigs) == 1 and first["deformed_by"] == {m: sorted(rigs) for m in ("EyeL", "EyeR", "Head", "Teeth")}, mode
        assert second == first, mode
        out = tmp_path / mode / "New.usdc"
        job = seen[mode]
        res = run_cli(
            "synth", "--target", job["target"], "--training", *job["training"], "--output", str(out), "--convert-units", "--quiet"
        )
        assert res.returncode == 0, res.stderr
        stage = Usd.Stage.Open(str(out))
        names, joints = _skeleton_of(stage)
        meshes = {p.GetName(): p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)}
        everything = np.concatenate([np.asarray(UsdGeom.Mesh(p).GetPointsAttr().Get()) for p in meshes.values()])
        diagonal = float(np.linalg.norm(np.ptp(everything, axis=0)))
        assert sorted(first["heads"]) == sorted(names), mode
        for bone, head in first["heads"].items():
            assert np.abs(np.array(head) - joints[bone]).max() < 1e-5 * diagonal, (mode, bone)
        for name, prim in meshes.items():
            want = _dense_weights(prim, len(names))
            groups = list(got[f"{mode}0:{name}:groups"])
            shown = np.stack([got[f"{mode}0:{name}:weights"][:, groups.index(j)] if j in groups else np.zeros(len(want)) for j in names], 1)
            assert np.abs(shown - want).max() < 1e-5, (mode, name)  # Blender holds weights in single precision


@pytest.mark.slow
@needs_bpy
def test_live_re_places_the_armatures_bones_where_the_command_line_places_the_joints_of_the_edited_sculpt(rigged_avatars, tmp_path):
    """Synthesize from the rigged avatars, live on, one side of the sculpt's head 3% wider: the
    exact answer moves the result's bones (their rest positions) to where `blendsynth synth` of
    the edited sculpt places its joints, to 1e-5 of the diagonal, in ticks of the main thread's
    own time under 50 ms, as live's other ticks; with the armature hidden, live stops in one line."""
    folder, _, sculpt = rigged_avatars
    (tmp_path / "job").mkdir()
    spec = {"training_dir": str(folder / "lib"), "sculpt": sculpt[: -len(".usdc")] + ".npz", "job_folder": str(tmp_path / "job")}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    seen = step_json(run_bpy("live_rig", str(tmp_path / "spec.json")), "BLENDSYNTH_LIVE_RIG")
    assert seen["first"] and seen["edited"]
    out = tmp_path / "New.usdc"
    res = run_cli("synth", "--target", seen["target"], "--training", *seen["training"], "--output", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    stage = Usd.Stage.Open(str(out))
    names, joints = _skeleton_of(stage)
    everything = np.concatenate([np.asarray(UsdGeom.Mesh(p).GetPointsAttr().Get()) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)])
    diagonal = float(np.linalg.norm(np.ptp(everything, axis=0)))
    assert sorted(seen["live"]) == sorted(names)
    moved = max(float(np.abs(np.array(seen["live"][b]) - seen["synthesized"][b]).max()) for b in names)
    assert moved > 1e-3 * diagonal  # the edit moved the joints (so the next line tests live, not Synthesize)
    for bone, head in seen["live"].items():
        assert np.abs(np.array(head) - joints[bone]).max() < 1e-5 * diagonal, bone
    assert seen["largest_tick_cpu"] < 0.05
    assert seen["hidden_error"] == (
        "live: the result's armature 'Skel' is hidden or not in the view layer, so its bones cannot be moved; "
        "show it and turn live on again"
    )


# --- the rule on hand-made stages (no Blender needed) ----------------------------------------
def _skinned_mesh(stage, root: str, name: str, points, topo, skel_path: str, joints: int):
    mesh = UsdGeom.Mesh.Define(stage, f"{root}/{name}")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(topo.face_counts.astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(topo.face_indices.astype(np.int32)))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel_path])
    n = len(points)
    binding.CreateJointIndicesPrimvar(False, 1).Set(Vt.IntArray.FromNumpy((np.arange(n) % joints).astype(np.int32)))
    binding.CreateJointWeightsPrimvar(False, 1).Set(Vt.FloatArray.FromNumpy(np.ones(n, dtype=np.float32)))


def _skeleton(stage, path: str, joints: list[str], bind=None, animated: bool = False):
    skel = UsdSkel.Skeleton.Define(stage, path)
    skel.CreateJointsAttr(Vt.TokenArray(joints))
    mats = bind if bind is not None else [Gf.Matrix4d(1.0)] * len(joints)
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray(mats))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray(mats))
    anim = UsdSkel.Animation.Define(stage, f"{path}/Anim")
    anim.CreateBlendShapesAttr(Vt.TokenArray(["smile"]))
    if animated:
        anim.CreateJointsAttr(Vt.TokenArray(joints))
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    return skel


def _character(path, eye_skeleton: dict) -> CharacterSource:
    """/C/Head: a SkelRoot whose Mesh is skinned to a two-joint rig; /C/Eye: a SkelRoot whose Mesh
    is bound to a Skeleton made by ``_skeleton(**eye_skeleton)`` (Blender's carrier by default)."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Z")
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/C").GetPrim())
    topo = grid_topology(3, 3)
    for name, skel_args, joints in (
        ("Head", {"joints": ["Neck", "Neck/Jaw"], "bind": [Gf.Matrix4d(1.0), Gf.Matrix4d(1.0).SetTranslate((0, 1, 0))]}, 2),
        ("Eye", {"joints": ["joint1"], **eye_skeleton}, 1),
    ):
        UsdSkel.Root.Define(stage, f"/C/{name}")
        _skeleton(stage, f"/C/{name}/Skel", **skel_args)
        _skinned_mesh(stage, f"/C/{name}", name, grid_points(3, 3, seed=len(name)), topo, f"/C/{name}/Skel", joints)
    stage.GetRootLayer().Save()
    src = CharacterSource(StageRef.parse(str(path)), Usd.TimeCode.Default(), "character")
    src.find_meshes()
    return src


def test_a_rig_beside_blenders_shape_key_skeletons_is_the_characters_rig(tmp_path):
    skin = _character(tmp_path / "c.usda", {}).read_skin()
    assert skin.skeleton_path == "/C/Head/Skel" and skin.joints == ["Neck", "Neck/Jaw"]
    assert skin.skinned == [False, True]  # meshes sorted: Eye/Eye (the carrier's: no skin), Head/Head


@pytest.mark.parametrize(
    "eye_skeleton",
    [{"bind": [Gf.Matrix4d(1.0).SetTranslate((0, 0, 1))]}, {"animated": True}],
    ids=["a joint placed off the origin", "a joint its animation moves"],
)
def test_a_one_joint_skeleton_that_can_move_points_is_a_rig_and_two_rigs_are_refused(tmp_path, eye_skeleton):
    src = _character(tmp_path / "c.usda", eye_skeleton)
    with pytest.raises(StageError) as err:
        src.read_skin()
    assert str(err.value) == (
        f"{tmp_path / 'c.usda'}:/C: the meshes are bound to 2 Skeletons with joints (/C/Eye/Skel, /C/Head/Skel); "
        "blendsynth places one rig per character: bind every skinned Mesh to one Skeleton"
    )


def test_skin_weights_on_a_skeleton_with_no_joints_are_refused(tmp_path):
    src = _character(tmp_path / "c.usda", {"joints": []})
    with pytest.raises(StageError) as err:
        src.read_skin()
    assert str(err.value) == (
        f"{tmp_path / 'c.usda'}:/C/Eye/Eye: the Mesh has skin weights but its Skeleton /C/Eye/Skel has no joints; "
        "author the joints or remove primvars:skel:jointIndices"
    )


def test_a_character_written_from_arrays_reads_back_as_its_meshes_and_shapes(tmp_path):
    """stage.arrays (what the add-on writes of the scene): meshes by name, points and sparse shapes as given."""
    from blendsynth.stage.arrays import MeshArrays, write_character
    from blendsynth.stage.load import load_inputs

    topo = grid_topology(4, 4)
    files = []
    for k in range(3):
        pts = grid_points(4, 4, seed=k)
        smile = pts.copy()
        smile[5] += [0.0, 0.1 * (k + 1), 0.0]
        eye = pts[:4] + 2.0
        meshes = [
            MeshArrays(name="Head", points=pts, face_counts=topo.face_counts, face_indices=topo.face_indices, shapes={"smile": smile}),
            MeshArrays(name="Eye", points=eye, face_counts=[4], face_indices=[0, 1, 2, 3], shapes={}),
        ]
        files.append(write_character(str(tmp_path / f"c{k}.usdc"), f"C{k}", meshes, meters_per_unit=0.01))
    inputs = load_inputs(files[0], files)
    assert inputs.mesh_paths == ["Eye", "Head"] and list(inputs.characters.names) == ["C0", "C1", "C2"]
    (smile,) = inputs.expressions()
    off = np.asarray(smile.offsets["C1"])
    assert np.allclose(off[4 + 5], [0, 0.2, 0], atol=1e-7) and np.count_nonzero(np.abs(off).sum(axis=1)) == 1
    assert np.allclose(inputs.target_points[4:], grid_points(4, 4, seed=0), atol=1e-6)


def _rigged_arrays(k: int):
    """Character ``k`` as the add-on writes a rigged one: a head skinned to two joints, an eye not skinned."""
    from blendsynth.stage.arrays import MeshArrays, SkeletonArrays

    topo = grid_topology(4, 4)
    pts = grid_points(4, 4, seed=k)
    smile = pts.copy()
    smile[5] += [0.0, 0.1, 0.0]
    n = len(pts)
    indices = np.stack([np.zeros(n, dtype=np.int32), np.ones(n, dtype=np.int32)], axis=1)
    weights = np.stack([np.linspace(0, 1, n), 1 - np.linspace(0, 1, n)], axis=1)
    bind = np.stack([np.eye(4), np.eye(4)])
    bind[1, 3, :3] = [0.0, 1.0 + 0.1 * k, 0.0]
    rest = bind.copy()
    rig = SkeletonArrays(["Neck", "Neck/Jaw"], bind, rest)
    meshes = [
        MeshArrays(
            name="Head",
            points=pts,
            face_counts=topo.face_counts,
            face_indices=topo.face_indices,
            shapes={"smile": smile},
            skin=(indices, weights),
        ),
        MeshArrays(name="Eye", points=pts[:4] + 2.0, face_counts=[4], face_indices=[0, 1, 2, 3], shapes={}),
    ]
    return meshes, rig


def test_a_rigged_character_written_from_arrays_reads_back_with_its_skeleton_and_skin(tmp_path):
    """stage.arrays with a rig (the add-on's collection of characters skinned to an armature): a
    SkelRoot, one Skeleton, the skinned mesh bound to it with its weights, the other mesh not skinned."""
    from blendsynth.stage.arrays import write_character

    meshes, rig = _rigged_arrays(1)
    path = write_character(str(tmp_path / "c.usdc"), "C", meshes, meters_per_unit=0.01, rig=rig)
    src = CharacterSource(StageRef.parse(path), Usd.TimeCode.Default(), "character")
    src.find_meshes()
    skin = src.read_skin()
    assert skin.skeleton_path == "/C/Skel" and skin.joints == ["Neck", "Neck/Jaw"] and skin.skinned == [False, True]
    assert np.allclose(skin.bind[1, 3, :3], [0.0, 1.1, 0.0])
    head = slice(4, 20)  # the meshes sorted: Eye (4 points), Head
    dense = np.zeros((16, 2))
    np.add.at(dense, (np.repeat(np.arange(16), 2), skin.indices[head].ravel()), skin.weights[head].ravel())
    assert np.allclose(dense, meshes[0].skin[1], atol=1e-7) and not skin.weights[:4].any()


def test_a_sculpt_whose_meshes_sit_elsewhere_under_its_root_matches_the_characters_meshes_by_name(tmp_path):
    """Blender writes a mesh skinned to an armature under the armature's SkelRoot (Rig/Head/Head)
    and the add-on writes a sculpt's meshes by name (Head): meshes whose paths differ but whose
    names match one to one are the same meshes, in the characters' order."""
    from blendsynth.stage.arrays import write_character
    from blendsynth.stage.load import load_inputs

    files = []
    for k in range(3):
        meshes, rig = _rigged_arrays(k)
        files.append(write_character(str(tmp_path / f"c{k}.usdc"), f"C{k}", meshes, rig=rig))
    stage = Usd.Stage.CreateNew(str(tmp_path / "sculpt.usda"))
    UsdGeom.SetStageUpAxis(stage, "Z")
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/S").GetPrim())
    meshes, _ = _rigged_arrays(2)
    for group, m in zip(("A", "B"), meshes):  # Head under A, Eye under B: sorted by path the other way round
        mesh = UsdGeom.Mesh.Define(stage, f"/S/{group}/{m.name}")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(m.points, dtype=np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.asarray(m.face_counts, dtype=np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(m.face_indices, dtype=np.int32)))
    stage.GetRootLayer().Save()
    inputs = load_inputs(str(tmp_path / "sculpt.usda"), files)
    assert inputs.mesh_paths == ["Eye", "Head"]
    assert np.allclose(inputs.target_points[:4], meshes[1].points) and np.allclose(inputs.target_points[4:], meshes[0].points)
    assert inputs.skins is not None and [s.joints for s in inputs.skins] == [["Neck", "Neck/Jaw"]] * 3
