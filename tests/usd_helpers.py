"""Write small procedural characters as USD stages for the tests."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from blendsynth.geometry.topology import Topology

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SAMPLES = os.path.join(ROOT, "sample_stages")
#: ../shared beside the checkout (read-only data: ICT face, OpenUSD's UsdSkel asset)
SHARED = os.path.join(os.path.dirname(ROOT), "shared")


def run_cli(*args, cwd=None):
    """Run the real command in a subprocess; returns CompletedProcess (text)."""
    return subprocess.run([sys.executable, "-m", "blendsynth", *args], capture_output=True, text=True, cwd=cwd)


def referencing_stage(path, root: str, asset: str, asset_prim: str, edit=None) -> str:
    """A centimetre, Y-up stage whose defaultPrim ``root`` references ``asset``'s ``asset_prim``;
    ``edit(stage)`` may add opinions before it is saved. Returns the path."""
    layer = Sdf.Layer.CreateNew(str(path))
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.SetStageUpAxis(stage, "Y")
    prim = stage.DefinePrim(root)
    prim.GetReferences().AddReference(asset, asset_prim)
    stage.SetDefaultPrim(prim)
    if edit is not None:
        edit(stage)
    layer.Save()
    return str(path)


def _mesh(stage, path, points, topo, translate=None):
    mesh = UsdGeom.Mesh.Define(stage, path)
    local = points if translate is None else points - np.asarray(translate)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(local.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(topo.face_counts.astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(topo.face_indices.astype(np.int32)))
    if translate is not None:
        mesh.AddTranslateOp().Set(Gf.Vec3d(*map(float, translate)))
    return mesh


def one_mesh_stage(path, root, topo, points_at):
    """A stage whose defaultPrim ``root`` holds one Mesh ``Face``; ``points_at`` maps a
    frame (None for the default time) to its points."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.SetStageUpAxis(stage, "Y")
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, f"/{root}").GetPrim())
    mesh = UsdGeom.Mesh.Define(stage, f"/{root}/Face")
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(topo.face_counts.astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(topo.face_indices.astype(np.int32)))
    for frame, pts in points_at.items():
        value = Vt.Vec3fArray.FromNumpy(np.asarray(pts, dtype=np.float32))
        mesh.GetPointsAttr().Set(value) if frame is None else mesh.GetPointsAttr().Set(value, frame)
    stage.GetRootLayer().Save()
    return str(path)


def split_face(layout):
    """The procedural face split into two meshes: 'Geo/Face' and 'Geo/Eyes' (index ranges)."""
    n_face = len(layout.uv)
    topo = layout.topology
    starts = topo.face_starts
    face_mask = np.array([topo.face_indices[s] < n_face for s in starts])
    parts = {}
    for name, mask, lo, hi in (("Geo/Face", face_mask, 0, n_face), ("Geo/Eyes", ~face_mask, n_face, topo.n_points)):
        if hi <= lo:
            continue
        counts = topo.face_counts[mask]
        idx = np.concatenate([topo.face_indices[s : s + c] for s, c in zip(starts[mask], counts)]) - lo
        parts[name] = (lo, hi, Topology.from_faces(counts, idx, hi - lo))
    return parts


def write_character(path, name, layout, neutral, expressions, *, plain=False, mpu=0.01, up="Y", translate_eyes=None):
    """A two-mesh character (face + eyes) with its expressions as BlendShapes or plain Meshes."""
    stage = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(stage, up)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    root = UsdGeom.Xform.Define(stage, f"/{name}")
    stage.SetDefaultPrim(root.GetPrim())
    parts = split_face(layout)
    meshes = {}
    for rel, (lo, hi, topo) in parts.items():
        t = translate_eyes if rel.endswith("Eyes") else None
        meshes[rel] = _mesh(stage, f"/{name}/{rel}", neutral[lo:hi], topo, t)
        if rel.endswith("Face"):
            st = UsdGeom.PrimvarsAPI(meshes[rel]).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
            st.Set(Vt.Vec2fArray.FromNumpy(((layout.uv + 1) / 2).astype(np.float32)))
    for rel, (lo, hi, topo) in parts.items():
        mesh = meshes[rel]
        t = translate_eyes if rel.endswith("Eyes") else None
        if plain:
            for e in expressions:
                _mesh(stage, f"/{name}/Expressions/{e.name}/{rel}", neutral[lo:hi] + e.offsets[name][lo:hi], topo, t)
            continue
        names, targets = [], []
        for e in expressions:
            off = e.offsets[name][lo:hi]
            moving = np.flatnonzero(np.any(off != 0, axis=1))
            if not len(moving):
                continue
            bs = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(e.name))
            bs.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(moving.astype(np.int32)))
            bs.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(off[moving].astype(np.float32)))
            for ib in e.inbetweens:
                inb = bs.CreateInbetween(ib.name)
                inb.SetWeight(ib.weight)
                inb.SetOffsets(Vt.Vec3fArray.FromNumpy(ib.offsets[name][lo:hi][moving].astype(np.float32)))
            names.append(e.name)
            targets.append(bs.GetPath())
        if names:
            binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
            binding.CreateBlendShapesAttr(Vt.TokenArray(names))
            binding.CreateBlendShapeTargetsRel().SetTargets(targets)
    stage.GetRootLayer().Save()
    return path


def deformed(stage, mesh_path, weights: dict[str, float]) -> np.ndarray:
    """Points of a Mesh with blend shape weights applied, computed by UsdSkel itself."""
    prim = stage.GetPrimAtPath(mesh_path)
    binding = UsdSkel.BindingAPI(prim)
    query = UsdSkel.BlendShapeQuery(binding)
    order = list(binding.GetBlendShapesAttr().Get() or [])
    w = Vt.FloatArray([float(weights.get(n, 0.0)) for n in order])
    sub_w, shape_idx, sub_idx = query.ComputeSubShapeWeights(w)
    pts = UsdGeom.Mesh(prim).GetPointsAttr().Get()
    ok = query.ComputeDeformedPoints(
        sub_w, shape_idx, sub_idx, query.ComputeBlendShapePointIndices(), query.ComputeSubShapePointOffsets(), pts
    )
    assert ok
    return np.asarray(pts, dtype=np.float64)


def skin_maps(tone, size=64, seed=0):
    """(diffuse, normal, roughness) maps in [0, 1] of a procedural skin of this tone: a little noise."""
    rng = np.random.default_rng(seed)
    noise = rng.normal(0, 1, (size, size)).astype(np.float32)
    diffuse = np.clip(np.asarray(tone, np.float32)[None, None, :] * (1 + 0.05 * noise[..., None]), 0, 1)
    gy, gx = np.gradient(noise * 0.2)
    n = np.stack([-gx, -gy, np.ones_like(gx)], axis=2)
    normal = (n / np.linalg.norm(n, axis=2, keepdims=True) * 0.5 + 0.5).astype(np.float32)
    rough = np.clip(0.5 + 0.05 * noise, 0, 1)[..., None].astype(np.float32)
    return diffuse, normal, rough


def textured_character(
    src,
    out,
    tone,
    *,
    size=64,
    maps=("diffuseColor", "normal", "roughness"),
    udim=False,
    seed=0,
    missing_file=False,
    pixels=None,
    roughness_ext=".exr",
):
    """A stage at ``out`` (.usda) that sublayers the character ``src`` and binds each of its Meshes a
    UsdPreviewSurface reading texture files written beside it (``tex/<stem>_<map>.png``, roughness a
    half EXR unless ``roughness_ext`` says otherwise; ``udim``: tiles 1001 and 1002 of each; ``pixels``:
    the (diffuse, normal, roughness) maps, else ``skin_maps``). Returns the stage's path."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

    from blendsynth.images import oiio

    folder = os.path.join(os.path.dirname(out), "tex")
    os.makedirs(folder, exist_ok=True)
    stem = os.path.splitext(os.path.basename(out))[0]
    diffuse, normal, rough = skin_maps(tone, size, seed) if pixels is None else pixels
    stage = Usd.Stage.CreateNew(out)
    stage.GetRootLayer().subLayerPaths = [os.path.relpath(src, os.path.dirname(out))]
    source = Usd.Stage.Open(src)
    root = source.GetDefaultPrim().GetPath()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(source))  # the root layer says its units, as a valid asset does
    UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.GetStageMetersPerUnit(source))
    stage.SetDefaultPrim(stage.GetPrimAtPath(root))
    looks = UsdGeom.Scope.Define(stage, root.AppendChild("Looks"))
    mat = UsdShade.Material.Define(stage, looks.GetPath().AppendChild("Skin"))
    surf = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("Surface"))
    surf.CreateIdAttr("UsdPreviewSurface")
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    reader = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("st"))
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    table = {
        "diffuseColor": (diffuse, ".png", "uint8", "rgb", Sdf.ValueTypeNames.Color3f),
        "normal": (normal, ".png", "uint8", "rgb", Sdf.ValueTypeNames.Normal3f),
        "roughness": (rough, roughness_ext, "half" if roughness_ext == ".exr" else "uint8", "r", Sdf.ValueTypeNames.Float),
    }
    for name in maps:
        px, ext, bits, output, kind = table[name]
        base = f"{stem}_{name}"
        for tile in (1001, 1002) if udim else (None,):
            file = os.path.join(folder, f"{base}{'' if tile is None else f'.{tile}'}{ext}")
            channels = ["R", "G", "B"] if px.shape[2] == 3 else ["Y"]
            oiio.write_image(file, px if tile != 1002 else px[::-1].copy(), channels, bits=bits)
            if missing_file:
                os.unlink(file)
        tex = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild(f"{name}Tex"))
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(f"./tex/{base}{'.<UDIM>' if udim else ''}{ext}")
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
        if name != "diffuseColor":
            tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
        if name == "normal":
            tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(2, 2, 2, 1))
            tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(-1, -1, -1, 0))
        tex.CreateOutput(output, Sdf.ValueTypeNames.Float if output == "r" else Sdf.ValueTypeNames.Float3)
        surf.CreateInput(name, kind).ConnectToSource(tex.ConnectableAPI(), output)
    for prim in source.Traverse():
        if prim.IsA(UsdGeom.Mesh) and "/Expressions/" not in str(prim.GetPath()):  # the character's meshes, not its shapes
            over = stage.OverridePrim(prim.GetPath())
            UsdShade.MaterialBindingAPI.Apply(over).Bind(mat)
    stage.GetRootLayer().Save()
    return out
