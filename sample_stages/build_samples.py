"""Rebuild the sample stages from the ICT Face Model Light face region.

    python sample_stages/build_samples.py [--ict PATH/ict_face_region.npz]

Writes, next to this script:
- ``Ada.usdc`` ... ``Esme.usdc``: five training characters (new identities from
  the ICT identity modes, seeds fixed), each with five expressions. ICT's
  expressions are generic (the same deltas for every identity), so to make the
  characters *move* differently each character scales each expression by its
  own amplitude (0.75-1.25) and its ``jawOpen`` carries an inbetween ``half``
  at weight 0.5 that lags (0.4 of the full delta). Four characters store
  expressions as UsdSkel BlendShapes (sparse ``pointIndices`` where most points
  are static); ``Dov`` stores them as plain Meshes under ``/Dov/Expressions``
  (its jawOpen inbetween is then absent: it shows the partial-coverage rule).
- ``sculpt.usdc``: the artist's rough neutral: another identity with a little
  smooth noise, standing elsewhere in space; ``sculpt_symmetric.usdc``: the same
  sculpt made mirror-symmetric across x (for ``--symmetry x``).
- ``bad/``: broken inputs for the tests (see ``bad/README.md``).

Units: centimetres (metersPerUnit 0.01), +Y up, as ICT. UVs (``primvars:st``)
are a front projection of the neutral face, for the texture-space maps.
The ICT data is MIT licensed: see ``LICENSE.ict`` beside this script.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from pxr import Kind, Sdf, Usd, UsdGeom, UsdSkel, Vt

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_ICT = os.path.join(HERE, "..", "..", "shared", "data", "ict_face_light", "ict_face_region.npz")
CHARACTERS = ("Ada", "Bram", "Cleo", "Dov", "Esme")
PLAIN_MESH_CHARACTER = "Dov"
EXPRESSIONS = ("jawOpen", "eyeBlink_L", "eyeBlink_R", "mouthSmile_L", "browInnerUp_L")
MODES = 30  # identity modes used


def identity(data, seed: int, strength: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    c = rng.normal(size=MODES) * strength
    return data["neutral"] + np.einsum("m,mnc->nc", c, data["identity_modes"][:MODES])


def uv_projection(neutral: np.ndarray) -> np.ndarray:
    lo, hi = neutral[:, :2].min(axis=0), neutral[:, :2].max(axis=0)
    return ((neutral[:, :2] - lo) / (hi - lo)).astype(np.float32)


def new_stage(path: str, root: str, mpu: float = 0.01, up: str = "Y", default_prim: bool = True, kind: str = "Xform"):
    """A stage whose root prim is an Xform, a SkelRoot (characters with blend
    shapes: UsdSkel wants bound meshes under one) or typeless (for references)."""
    if os.path.exists(path):
        os.unlink(path)
    stage = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(stage, up)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    prim = {
        "Xform": lambda: UsdGeom.Xform.Define(stage, f"/{root}").GetPrim(),
        "SkelRoot": lambda: UsdSkel.Root.Define(stage, f"/{root}").GetPrim(),
        "": lambda: stage.DefinePrim(f"/{root}"),
    }[kind]()
    Usd.ModelAPI(prim).SetKind(Kind.Tokens.component)
    if default_prim:
        stage.SetDefaultPrim(prim)
    return stage


def define_mesh(stage, path: str, points: np.ndarray, faces: np.ndarray, st: np.ndarray | None = None):
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 4, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.astype(np.int32).ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateExtentAttr(UsdGeom.Mesh.ComputeExtent(mesh.GetPointsAttr().Get()))
    if st is not None:
        pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
        pv.Set(Vt.Vec2fArray.FromNumpy(st))
    return mesh


def add_blendshape(stage, mesh, name: str, offsets: np.ndarray, inbetweens=()):
    bs = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(name))
    moving = np.flatnonzero(np.any(offsets != 0, axis=1) | np.any([np.any(o != 0, axis=1) for _, _, o in inbetweens] or [False], axis=0))
    sparse = len(moving) < 0.5 * len(offsets)
    pick = (lambda a: a[moving]) if sparse else (lambda a: a)
    if sparse:
        bs.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(moving.astype(np.int32)))
    bs.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(pick(offsets).astype(np.float32)))
    for ib_name, weight, ib_off in inbetweens:
        ib = bs.CreateInbetween(ib_name)
        ib.SetWeight(weight)
        ib.SetOffsets(Vt.Vec3fArray.FromNumpy(pick(ib_off).astype(np.float32)))
    return bs


def write_character(path, name, neutral, faces, st, expressions, plain_meshes=False):
    stage = new_stage(path, name, kind="Xform" if plain_meshes else "SkelRoot")
    mesh = define_mesh(stage, f"/{name}/Face", neutral, faces, st)
    if plain_meshes:
        UsdGeom.Scope.Define(stage, f"/{name}/Expressions")
        for e, (off, _) in expressions.items():
            m = define_mesh(stage, f"/{name}/Expressions/{e}", neutral + off, faces)
            UsdGeom.Imageable(m).CreateVisibilityAttr(UsdGeom.Tokens.invisible)
    else:
        binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        shapes = [add_blendshape(stage, mesh, e, off, ibs) for e, (off, ibs) in expressions.items()]
        binding.CreateBlendShapesAttr(Vt.TokenArray(list(expressions)))
        binding.CreateBlendShapeTargetsRel().SetTargets([s.GetPath() for s in shapes])
    stage.GetRootLayer().Save()


def build(ict_path: str) -> None:
    data = np.load(ict_path)
    faces = data["faces"]
    names = list(data["expression_names"])
    deltas = {e: data["expression_deltas"][names.index(e)].astype(np.float64) for e in EXPRESSIONS}
    st = uv_projection(data["neutral"])
    rng = np.random.default_rng(2024)
    for k, name in enumerate(CHARACTERS):
        neutral = identity(data, seed=100 + k, strength=1.2)
        amp = rng.uniform(0.75, 1.25, size=len(EXPRESSIONS))
        exprs = {}
        for a, e in zip(amp, EXPRESSIONS):
            off = a * deltas[e]
            ibs = [("half", 0.5, 0.4 * off)] if e == "jawOpen" else []
            exprs[e] = (off, ibs)
        write_character(os.path.join(HERE, f"{name}.usdc"), name, neutral, faces, st, exprs, plain_meshes=name == PLAIN_MESH_CHARACTER)

    # the sculpt: a new identity, roughened by smooth noise, moved away
    sculpt = identity(data, seed=999, strength=1.0)
    p = sculpt - sculpt.mean(axis=0)
    noise = 0.08 * np.sin(p[:, [1]] * 0.35 + 1.0) * np.cos(p[:, [0]] * 0.3) * np.array([[0.3, 0.2, 1.0]])
    sculpt = sculpt + noise + np.array([0.0, 0.0, 5.0])
    stage = new_stage(os.path.join(HERE, "sculpt.usdc"), "Sculpt")
    define_mesh(stage, "/Sculpt/Face", sculpt, faces, st)
    mark_sculpt(stage)
    stage.GetRootLayer().Save()
    build_symmetric(data, faces, st, sculpt)
    build_bad(data, faces, st)


def build_symmetric(data, faces, st, sculpt) -> None:
    """``sculpt_symmetric.usdc``: the sculpt made mirror-symmetric across x (the ICT
    topology's own mirror, found by blendsynth's ``mirror_map`` on the generic neutral),
    for the quick start's ``--symmetry x``."""
    sys.path.insert(0, os.path.join(HERE, "..", "src"))
    from blendsynth.geometry.symmetry import mirror_map
    from blendsynth.geometry.topology import Topology

    topo = Topology.from_faces(np.full(len(faces), 4), faces.ravel(), len(sculpt))
    mirror = mirror_map(data["neutral"].astype(np.float64), topo, "x", what="the ICT neutral")
    stage = new_stage(os.path.join(HERE, "sculpt_symmetric.usdc"), "Sculpt")
    define_mesh(stage, "/Sculpt/Face", mirror.symmetrize(sculpt), faces, st)
    mark_sculpt(stage)
    stage.GetRootLayer().Save()


def mark_sculpt(stage) -> None:
    """The sculpt marked as one (``tokens.SCULPT_MARK``, as the sculpt stages hosts write are): a
    training folder of these samples (Blender's panel) skips it, never refuses it as a character."""
    stage.GetRootLayer().customLayerData = {"blendsynthSculpt": True}


def build_bad(data, faces, st) -> None:
    """Broken inputs, each small: most reference a good character and break one thing."""
    bad = os.path.join(HERE, "bad")
    os.makedirs(bad, exist_ok=True)

    def referencing(fname, root, target="Ada", mpu=0.01, up="Y"):
        stage = new_stage(os.path.join(bad, fname), root, mpu=mpu, up=up, kind="")
        stage.GetPrimAtPath(f"/{root}").GetReferences().AddReference(f"../{target}.usdc", f"/{target}")
        return stage

    # a character authored in metres beside centimetre ones (a reference would not
    # do: referenced geometry keeps the units of the asset it comes from)
    stage = new_stage(os.path.join(bad, "units_metres.usdc"), "Metric", mpu=1.0)
    define_mesh(stage, "/Metric/Face", identity(data, seed=8) * 0.01, faces)
    stage.GetRootLayer().Save()
    # faces wired differently
    stage = referencing("mismatched_topology.usdc", "Twisted")
    idx = faces.astype(np.int32).ravel().copy()
    idx[[40, 41]] = idx[[41, 40]]
    UsdGeom.Mesh(stage.OverridePrim("/Twisted/Face")).CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx))
    stage.GetRootLayer().Save()
    # a NaN in the points
    stage = referencing("nan_points.usdc", "Broken")
    pts = identity(data, seed=7).astype(np.float32)
    pts[1234] = np.nan
    UsdGeom.Mesh(stage.OverridePrim("/Broken/Face")).CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    stage.GetRootLayer().Save()
    # no defaultPrim
    stage = new_stage(os.path.join(bad, "no_default_prim.usda"), "Nobody", default_prim=False)
    stage.GetRootLayer().Save()
    # a character root without any Mesh
    stage = new_stage(os.path.join(bad, "no_mesh.usda"), "Empty")
    UsdGeom.Xform.Define(stage, "/Empty/Geo")
    stage.GetRootLayer().Save()
    # not USD at all
    with open(os.path.join(bad, "unreadable.usda"), "w") as f:
        f.write("#usda 1.0\nthis is not a stage {\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ict", default=DEFAULT_ICT, help="path of ict_face_region.npz")
    args = ap.parse_args(argv)
    if not os.path.exists(args.ict):
        print(f"build_samples: {args.ict}: not found (pass --ict)", file=sys.stderr)
        return 1
    build(args.ict)
    return 0


if __name__ == "__main__":
    sys.exit(main())
