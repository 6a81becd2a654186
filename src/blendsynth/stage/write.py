"""Author the synthesized character as a UsdSkel asset (``outputs.OutputSet`` puts it in place).

Layout (``<Name>`` is the output's root, its defaultPrim)::

    /<Name>                      SkelRoot, kind = component
        /<mesh path>             Mesh, as in the training characters (points in root space)
            /<shape>             BlendShape per expression (sparse pointIndices when
                                 fewer than half the points move), inbetweens kept
        /Skel                    Skeleton (the training rigs' joints, placed; none without rigs) bound to every Mesh
            /Anim                SkelAnimation: each expression ramps 0 -> 1 -> 0 in turn

Each Mesh also carries the composition: ``primvars:blendsynth:weights``
(vertex, elementSize = number of characters, columns in the order of the
``blendsynth:characters`` attribute), one ``primvars:blendsynth:weight:<name>``
per character, ``primvars:blendsynth:label`` (row of ``blendsynth:labelSets``),
``primvars:blendsynth:residual`` and a ``primvars:displayColor`` of the
weights mixed over a fixed palette (pure regions show their character's colour).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, cast

import numpy as np
from pxr import Gf, Kind, Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from ..errors import OutputError
from ..geometry.topology import vertex_normals
from ..images.textures import WrittenMap
from ..model import Composition, SynthesizedExpression
from ..palette import blended_colours, heat
from ..version import __version__
from . import tokens
from .layer_data import JSONObject, to_vt_dictionary
from .meshes import MeshTemplate
from .schema import apply_api, schema_attribute
from .load import Inputs
from .files import usd_error_text

#: A shape is written sparse (pointIndices) when fewer than this share of points move.
SPARSE_FRACTION = 0.5

#: Mesh attributes copied from the first training character as they are.


@dataclass(kw_only=True)
class WriteSummary:
    path: str
    meshes: int = 0
    blend_shapes: int = 0
    inbetweens: int = 0
    sparse_shapes: int = 0
    frames: int = 0


def used_layer_paths(stage: Usd.Stage) -> set[str]:
    """Real paths of every layer a stage uses (its root layer, sublayers, references, payloads)."""
    return {os.path.realpath(layer.realPath) for layer in stage.GetUsedLayers() if layer.realPath}


def stage_files(path: str) -> Mapping[str, str]:
    """{real path: what it is} of every file the stage at ``path`` reads: its layers (sublayers,
    references, payloads: "an input stage") and every asset path their attributes author (texture
    files with each UDIM tile, masks), by ``UsdUtils.ComputeAllDependencies``, a recipe's output
    left out (written, not read); empty when it cannot be read (the job says why). What a command
    checks its own files (--log-file, convert's and batch's --report) against before any work."""
    from pxr import UsdUtils

    from ..errors import unreadable_file
    from .files import quiet_native_stderr

    if unreadable_file(path, "a USD file"):
        return {}
    outputs: dict[str, set[str]] = {}  # layer -> the paths its recipes' outputs author

    def written(layer) -> set[str]:
        if layer.identifier not in outputs:
            found = outputs[layer.identifier] = set()

            def visit(at):
                if at.IsPropertyPath() and at.name == tokens.RECIPE_OUTPUT:
                    value = layer.GetAttributeAtPath(at).default
                    if isinstance(value, Sdf.AssetPath) and value.path:
                        found.add(value.path)

            layer.Traverse(Sdf.Path.absoluteRootPath, visit)
        return outputs[layer.identifier]

    def skip_outputs(layer, info):
        return UsdUtils.DependencyInfo() if info.assetPath in written(layer) else info

    try:
        with quiet_native_stderr():  # (it warns of every UDIM path it then expands itself)
            layers, assets, _ = UsdUtils.ComputeAllDependencies(path, skip_outputs)
    except Tf.ErrorException:
        return {}
    files = {os.path.realpath(a): f"a file {path} uses (a texture or a mask)" for a in assets}
    files.update({os.path.realpath(layer.realPath): "an input stage" for layer in layers if layer.realPath})
    return files


def input_layer_paths(inputs: Inputs) -> set[str]:
    """Real paths of every layer the input stages use (a result must never overwrite one);
    for a recipe the target's stage is the recipe stage, so its layers are among them."""
    paths = set()
    for src in [inputs.target, *inputs.training]:
        paths |= set(src.files)  # the layers as read (never the stages again: their files may have changed)
        paths.add(os.path.realpath(src.ref.file))
    return paths


def export_layer(stage: Usd.Stage | Sdf.Layer, path: str) -> None:
    """Export a stage's root layer (or an ``Sdf.Layer``) to ``path``, or raise OutputError.

    Writes ``path`` directly: callers hand it a file of ``outputs.OutputSet``,
    which checks destinations first and moves every output into place together.
    """
    layer = stage if isinstance(stage, Sdf.Layer) else stage.GetRootLayer()
    try:
        ok = layer.Export(path)
    except Tf.ErrorException as e:
        raise OutputError(f"{path}: USD could not write it: {usd_error_text(e)}; previous outputs kept") from None
    if not ok:
        raise OutputError(f"{path}: USD could not write it; previous outputs kept")


def _matrices(m: np.ndarray) -> Vt.Matrix4dArray:
    return Vt.Matrix4dArray([Gf.Matrix4d(*map(float, x.ravel())) for x in m])


def _vt(value: np.ndarray, kind):
    return kind.FromNumpy(np.ascontiguousarray(value))


def _identifier(name: str, used: set[str]) -> str:
    ident = Tf.MakeValidIdentifier(name)
    base, k = ident, 1
    while ident in used:
        k += 1
        ident = f"{base}_{k}"
    used.add(ident)
    return ident


def _primvar(pvs, name, type_name, values, element_size=1):
    pv = pvs.CreatePrimvar(name, type_name, UsdGeom.Tokens.vertex, element_size)
    pv.Set(values)
    return pv


def author_composition(prim: Usd.Prim, comp: Composition, sl: slice, char_ids: list[str]) -> None:
    """The per-vertex composition on one Mesh (a def or an over): primvars, the
    ResultAPI and its attributes, and the ``blendsynthView`` look variants."""
    from ..compose.composer import Composer

    pvs = UsdGeom.PrimvarsAPI(prim)
    every_residual = Composer.residual_of(comp)  # (computed here when the composition deferred it)
    w = comp.weights[sl]
    k = w.shape[1]
    w32 = w.astype(np.float32)
    _primvar(pvs, tokens.WEIGHTS_PRIMVAR, Sdf.ValueTypeNames.FloatArray, _vt(w32.ravel(), Vt.FloatArray), k)
    for j, ident in enumerate(char_ids):
        _primvar(pvs, tokens.WEIGHT_PRIMVAR_PREFIX + ident, Sdf.ValueTypeNames.FloatArray, _vt(w32[:, j], Vt.FloatArray))
    _primvar(pvs, tokens.LABEL_PRIMVAR, Sdf.ValueTypeNames.IntArray, _vt(comp.labels[sl].astype(np.int32), Vt.IntArray))
    residual = every_residual[sl]
    _primvar(pvs, tokens.RESIDUAL_PRIMVAR, Sdf.ValueTypeNames.FloatArray, _vt(residual.astype(np.float32), Vt.FloatArray))
    apply_api(prim, tokens.RESULT_API)
    r = comp.report
    schema_attribute(prim, tokens.CHARACTERS_ATTR).Set(Vt.TokenArray(list(comp.characters)))
    schema_attribute(prim, tokens.LABEL_SETS_ATTR).Set(_vt(comp.subsets.astype(np.int32).ravel(), Vt.IntArray))
    schema_attribute(prim, tokens.SET_SIZE_ATTR).Set(int(comp.subsets.shape[1]))
    schema_attribute(prim, tokens.RESULT_VERSION).Set(__version__)
    schema_attribute(prim, tokens.RESULT_ITERATIONS).Set(int(r.bp_iterations))
    schema_attribute(prim, tokens.RESULT_STOP_REASON).Set(r.bp_stop_reason)
    schema_attribute(prim, tokens.RESULT_ENERGY).Set(float(min(r.energies)) if r.energies else 0.0)
    schema_attribute(prim, tokens.RESULT_MEAN_RESIDUAL).Set(float(every_residual.mean()))
    # displayColor only inside the variants: a base opinion would hide them all
    looks = {tokens.VIEW_DOMINANT: blended_colours(w), tokens.VIEW_PLAIN: None}
    for j, ident in enumerate(char_ids):
        looks[tokens.VIEW_WEIGHT_PREFIX + ident] = heat(w[:, j], 1.0)
    top = float(np.percentile(every_residual, 99)) if every_residual.size else 1.0
    looks[tokens.VIEW_RESIDUAL] = heat(residual, top or 1.0)
    vset = prim.GetVariantSets().AddVariantSet(tokens.VIEW_VARIANT_SET)
    mesh = UsdGeom.Mesh(prim)
    for name, colours in looks.items():
        vset.AddVariant(name)
        vset.SetVariantSelection(name)
        with vset.GetVariantEditContext():
            if colours is None:
                mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([(0.72, 0.72, 0.72)]))
            else:
                mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex).Set(_vt(colours.astype(np.float32), Vt.Vec3fArray))
    vset.SetVariantSelection(tokens.VIEW_DOMINANT)


def character_identifiers(names: Sequence[str]) -> list[str]:
    used: set[str] = set()
    return [_identifier(n, used) for n in names]


def is_our_overlay(path: str) -> bool:
    """Whether ``path`` is an overlay blendsynth wrote (only ``over``s, with our provenance):
    the one kind of input layer a job may replace, as ``--overlay``, when the sculpt's
    stage sublayers it to show the results (its opinions are the results, never the sculpt's)."""
    if not os.path.isfile(path):
        return False
    try:
        layer = Sdf.Layer.FindOrOpen(path)
    except Tf.ErrorException:  # not a layer its name says it is (a .usda name for a crate file): an input, never ours
        return False
    if layer is None:
        return False
    prims = layer.rootPrims
    return bool(prims) and all(p.specifier == Sdf.SpecifierOver for p in prims) and tokens.PROVENANCE_KEY in layer.customLayerData


def write_overlay(path: str, inputs: Inputs, comp: Composition, provenance: JSONObject) -> None:
    """Only the results, as ``over``s on the target's own mesh paths: a layer to
    sublayer over the sculptor's stage, which is never rewritten. ``provenance``: the job's, as the
    JSON it writes (the stage never imports the job's records)."""
    stage = Usd.Stage.CreateInMemory()
    tgt = inputs.target
    UsdGeom.SetStageUpAxis(stage, tgt.up_axis)
    UsdGeom.SetStageMetersPerUnit(stage, tgt.meters_per_unit)
    ids = character_identifiers(comp.characters)
    for i, ms in enumerate(tgt.meshes):
        prim = stage.OverridePrim(ms.prim_path)
        author_composition(prim, comp, inputs.mesh_slice(i), ids)
    stage.SetDefaultPrim(stage.GetPrimAtPath(tgt.root.GetPath().GetPrefixes()[0]))  # a root prim, even for a Mesh target
    layer = stage.GetRootLayer()
    layer.customLayerData = {tokens.PROVENANCE_KEY: to_vt_dictionary(provenance)}
    export_layer(stage, path)


class SkinRig(Protocol):
    """The rig a result carries (``job.rig.Rig``): its joints, their bind and rest transforms (J, 4, 4),
    each point's joint indices and weights (n, I), the skinning method, and which meshes are skinned."""

    joints: list[str]
    bind: np.ndarray
    rest: np.ndarray
    indices: np.ndarray
    weights: np.ndarray
    method: str
    skinned: list[bool]


class AssetWriter:
    """Builds the result stage in memory; ``save`` exports it (into an OutputSet file)."""

    def __init__(self, inputs: Inputs, composition: Composition, neutral: np.ndarray, name: str, rig: SkinRig | None = None):
        self.inputs = inputs
        self.rig = rig
        self.composition = composition
        self.neutral = neutral
        self.stage = Usd.Stage.CreateInMemory()
        tgt = inputs.target
        UsdGeom.SetStageUpAxis(self.stage, tgt.up_axis)
        UsdGeom.SetStageMetersPerUnit(self.stage, tgt.meters_per_unit)
        self.root_path = Sdf.Path.absoluteRootPath.AppendChild(Tf.MakeValidIdentifier(name))
        root = UsdSkel.Root.Define(self.stage, self.root_path)
        Usd.ModelAPI(root.GetPrim()).SetKind(Kind.Tokens.component)
        self.stage.SetDefaultPrim(root.GetPrim())
        self.skel = UsdSkel.Skeleton.Define(self.stage, self.root_path.AppendChild(tokens.SKELETON_NAME))
        self.skel.CreateJointsAttr(Vt.TokenArray(rig.joints if rig is not None else []))
        if rig is not None:
            self.skel.CreateBindTransformsAttr().Set(_matrices(rig.bind))
            self.skel.CreateRestTransformsAttr().Set(_matrices(rig.rest))
        self.meshes: list[UsdGeom.Mesh] = []
        self._shape_names: list[list[str]] = []
        self._shape_targets: list[list[Sdf.Path]] = []
        self._used_names: list[set[str]] = []
        self._expressions: list[tuple[str, list[float]]] = []
        self.summary = WriteSummary(path="")
        self._normal_cache: dict[int, np.ndarray] = {}
        self._author_meshes()

    # -- meshes ----------------------------------------------------------------------
    def _author_meshes(self) -> None:
        template = self.inputs.training[0]
        comp = self.composition
        char_ids = character_identifiers(comp.characters)
        for i, ms in enumerate(template.meshes):
            path = self.root_path.AppendPath(Sdf.Path(ms.rel_path))
            for anc in reversed(path.GetParentPath().GetPrefixes()):
                if anc.HasPrefix(self.root_path) and anc != self.root_path and not self.stage.GetPrimAtPath(anc):
                    UsdGeom.Xform.Define(self.stage, anc)
            mesh = UsdGeom.Mesh.Define(self.stage, path)
            if ms.template is None:  # read once, when the inputs were gathered (load.prepare_training)
                template.read_templates()
            tpl = cast(MeshTemplate, ms.template)  # (read_templates reads every mesh's)
            for attr_name, value in tpl.attributes.items():
                mesh.GetPrim().GetAttribute(attr_name).Set(value)
            for attr_name in ("subdivisionScheme", "orientation"):  # fallbacks differ by renderer: author them
                attr = mesh.GetPrim().GetAttribute(attr_name)
                if not attr.HasAuthoredValue():
                    attr.Set(attr.Get())
            self._copy_primvars(tpl, mesh)
            sl = self.inputs.mesh_slice(i)
            pts = self.neutral[sl].astype(np.float32)
            mesh.GetPointsAttr().Set(_vt(pts, Vt.Vec3fArray))
            mesh.GetExtentAttr().Set(UsdGeom.Mesh.ComputeExtent(mesh.GetPointsAttr().Get()))
            author_composition(mesh.GetPrim(), comp, sl, char_ids)
            binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
            binding.CreateSkeletonRel().SetTargets([self.skel.GetPath()])
            if self.rig is not None and self.rig.skinned[i]:
                self._author_skin(binding, sl)
            self.meshes.append(mesh)
            self._shape_names.append([])
            self._shape_targets.append([])
            self._used_names.append(set())
        self.summary.meshes = len(self.meshes)

    def _author_skin(self, binding, sl: slice) -> None:
        """Skin weights (vertex, elementSize = influences) in the Skeleton's joint order; the
        points are the bind pose in the Skeleton's space (geomBindTransform identity)."""
        rig = self.rig
        assert rig is not None  # only a skinned mesh (of a rig) is bound
        size = rig.indices.shape[1]
        binding.CreateJointIndicesPrimvar(False, size).Set(_vt(rig.indices[sl].astype(np.int32).ravel(), Vt.IntArray))
        binding.CreateJointWeightsPrimvar(False, size).Set(_vt(rig.weights[sl].astype(np.float32).ravel(), Vt.FloatArray))
        binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(1.0))
        binding.CreateSkinningMethodAttr().Set(rig.method)

    def _copy_primvars(self, template: MeshTemplate, mesh: UsdGeom.Mesh) -> None:
        out = UsdGeom.PrimvarsAPI(mesh.GetPrim())
        for pv in template.primvars:
            name = f"primvars:{pv.name}"
            if name in tokens.NOT_COPIED_PRIMVARS or name.startswith((f"primvars:{tokens.NAMESPACE}:", "primvars:skel:")):
                continue
            new = out.CreatePrimvar(pv.name, pv.type_name, pv.interpolation, pv.element_size)
            new.Set(pv.value)
            if pv.indices is not None:
                new.SetIndices(pv.indices)

    # -- expressions -----------------------------------------------------------------
    def _normals(self, i: int, offsets: np.ndarray) -> np.ndarray:
        ms = self.inputs.training[0].meshes[i]
        sl = self.inputs.mesh_slice(i)
        if i not in self._normal_cache:
            self._normal_cache[i] = vertex_normals(self.neutral[sl], ms.topology)
        return vertex_normals(self.neutral[sl] + offsets, ms.topology) - self._normal_cache[i]

    def add_expression(self, shape: SynthesizedExpression, normal_offsets: bool = False) -> None:
        """Author one synthesized expression on every mesh it moves."""
        wrote = False
        for i, mesh in enumerate(self.meshes):
            sl = self.inputs.mesh_slice(i)
            fields = [shape.offsets[sl]] + [ib.offsets[sl] for ib in shape.inbetweens]
            moving = np.zeros(sl.stop - sl.start, dtype=bool)
            for f in fields:  # a point moves if any of its coordinates does (column by column: faster than any(axis=1), decision 018)
                for c in range(f.shape[1]):
                    moving |= f[:, c] != 0
            if not moving.any() and (wrote or i < len(self.meshes) - 1):
                continue
            wrote = True
            ident = _identifier(shape.name, self._used_names[i])
            bs = UsdSkel.BlendShape.Define(self.stage, mesh.GetPath().AppendChild(ident))
            n = len(moving)
            sparse = moving.sum() < SPARSE_FRACTION * n
            idx = np.flatnonzero(moving) if moving.any() else np.array([0])

            def pick(a, idx=idx, sparse=sparse):
                return a[idx] if sparse else a

            if sparse:
                bs.CreatePointIndicesAttr().Set(_vt(idx.astype(np.int32), Vt.IntArray))
                self.summary.sparse_shapes += 1
            bs.CreateOffsetsAttr().Set(_vt(pick(shape.offsets[sl]).astype(np.float32), Vt.Vec3fArray))
            if normal_offsets:
                bs.CreateNormalOffsetsAttr().Set(_vt(pick(self._normals(i, shape.offsets[sl])).astype(np.float32), Vt.Vec3fArray))
            for ib in shape.inbetweens:
                inb = bs.CreateInbetween(Tf.MakeValidIdentifier(ib.name))
                inb.SetWeight(float(ib.weight))
                inb.SetOffsets(_vt(pick(ib.offsets[sl]).astype(np.float32), Vt.Vec3fArray))
                if normal_offsets:
                    inb.SetNormalOffsets(_vt(pick(self._normals(i, ib.offsets[sl])).astype(np.float32), Vt.Vec3fArray))
                self.summary.inbetweens += 1
            self._shape_names[i].append(shape.name)
            self._shape_targets[i].append(bs.GetPath())
            self.summary.blend_shapes += 1
        self._expressions.append((shape.name, sorted(ib.weight for ib in shape.inbetweens)))

    # -- animation, provenance, save ---------------------------------------------------
    def _author_bindings_and_animation(self) -> None:
        for mesh, names, targets in zip(self.meshes, self._shape_names, self._shape_targets):
            binding = UsdSkel.BindingAPI(mesh.GetPrim())
            binding.CreateBlendShapesAttr().Set(Vt.TokenArray(names))
            binding.CreateBlendShapeTargetsRel().SetTargets(targets)
        anim = UsdSkel.Animation.Define(self.stage, self.skel.GetPath().AppendChild(tokens.ANIMATION_NAME))
        anim.CreateJointsAttr(Vt.TokenArray(self.rig.joints if self.rig is not None else []))
        if self.rig is not None:  # the joints stay at rest while the expressions play
            anim.SetTransforms(_matrices(self.rig.rest), Usd.TimeCode.Default())
        all_names = [n for n, _ in self._expressions]
        anim.CreateBlendShapesAttr().Set(Vt.TokenArray(all_names))
        UsdSkel.BindingAPI.Apply(self.skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
        attr = anim.CreateBlendShapeWeightsAttr()
        f = tokens.FRAMES_PER_EXPRESSION
        k = len(all_names)
        attr.Set(Vt.FloatArray.FromNumpy(np.zeros(k, np.float32)), 0.0)
        for j, (_, ib_weights) in enumerate(self._expressions):
            start = j * f
            peak = max([1.0, *ib_weights])
            low = min([0.0, *ib_weights])
            keys = [(start, 0.0), (start + f * 0.5, peak)]
            keys += [(start + f * 0.8, low)] if low < 0 else []
            keys += [(start + f, 0.0)]
            for t, v in keys:
                w = np.zeros(k, np.float32)
                w[j] = v
                attr.Set(Vt.FloatArray.FromNumpy(w), float(t))
        end = max(1, k * f)
        self.stage.SetStartTimeCode(0)
        self.stage.SetEndTimeCode(end)
        self.stage.SetTimeCodesPerSecond(tokens.TIME_CODES_PER_SECOND)
        self.stage.SetFramesPerSecond(tokens.TIME_CODES_PER_SECOND)
        self.summary.frames = end

    def add_materials(self, maps: Mapping[int, Sequence[WrittenMap]], folder: str) -> None:
        """A UsdPreviewSurface material per textured mesh, bound to it: a UsdUVTexture per composed
        map (``textures.WrittenMap``: its file in ``folder``, a path relative to the result's layer),
        reading the UVs and feeding the input as the first character's texture did, with its
        output, scale, bias and colour space."""
        if not maps:
            return
        looks = UsdGeom.Scope.Define(self.stage, self.root_path.AppendChild(tokens.LOOKS_SCOPE))
        used: set[str] = set()
        for i, written in sorted(maps.items()):
            mesh = self.meshes[i]
            name = _identifier(f"{mesh.GetPrim().GetName()}Skin", used)
            material = UsdShade.Material.Define(self.stage, looks.GetPath().AppendChild(name))
            surface = UsdShade.Shader.Define(self.stage, material.GetPath().AppendChild("PreviewSurface"))
            surface.CreateIdAttr("UsdPreviewSurface")
            material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
            readers: dict[str, UsdShade.Shader] = {}
            for wm in written:
                like = wm.like
                if like.varname not in readers:
                    rd = UsdShade.Shader.Define(self.stage, material.GetPath().AppendChild(_identifier(f"{like.varname}Reader", used)))
                    rd.CreateIdAttr("UsdPrimvarReader_float2")
                    rd.CreateInput("varname", Sdf.ValueTypeNames.String).Set(like.varname)
                    readers[like.varname] = rd
                tex = UsdShade.Shader.Define(self.stage, material.GetPath().AppendChild(_identifier(f"{wm.input}Texture", used)))
                tex.CreateIdAttr("UsdUVTexture")
                tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(f"./{folder}/{wm.file}"))
                tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(readers[like.varname].ConnectableAPI(), "result")
                # normals and roughness are data, never colour-managed (UsdValidation asks for raw)
                space = like.colour_space if wm.input == "diffuseColor" else "raw"
                tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(space)
                for key, value in (("scale", like.scale), ("bias", like.bias)):
                    if value is not None:
                        tex.CreateInput(key, Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*value))
                single = like.output in ("r", "g", "b", "a")
                out_type = Sdf.ValueTypeNames.Float if single else Sdf.ValueTypeNames.Float3
                tex.CreateOutput(like.output, out_type)
                in_type = {"diffuseColor": Sdf.ValueTypeNames.Color3f, "normal": Sdf.ValueTypeNames.Normal3f}.get(
                    wm.input, Sdf.ValueTypeNames.Float
                )
                surface.CreateInput(wm.input, in_type).ConnectToSource(tex.ConnectableAPI(), like.output)
            UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)

    def save(self, path: str, provenance: JSONObject) -> WriteSummary:
        """Bind the shapes, author the animation and ``provenance`` (the job's, as the JSON it writes), and export to ``path``."""
        self._author_bindings_and_animation()
        layer = self.stage.GetRootLayer()
        data = dict(layer.customLayerData)
        data[tokens.PROVENANCE_KEY] = to_vt_dictionary(provenance)
        layer.customLayerData = data
        export_layer(self.stage, path)
        self.summary.path = path
        return self.summary
