"""``blendsynth validate``: UsdValidation's validators plus blendsynth's own checks (``checks``).

UsdValidation catches missing stage metadata and UsdSkel binding misuse, but not wrong primvar
lengths or inconsistent blend shape data, so blendsynth checks those itself (``checks``' docstring
lists what). Each problem is a ``findings.Finding``; blendsynth's checks are also registered with
UsdValidation (keyword "blendsynth") for any tool in the process.
"""

from __future__ import annotations

import os
from collections.abc import Set

from pxr import Sdf, Tf, Usd, UsdGeom, UsdValidation

from ..errors import BlendsynthError
from . import tokens
from .checks import check_mesh, check_recipes
from .files import composition_errors, crate_files_read_not_mapped, open_stage, quiet_native_stderr, usd_error_text
from .findings import Finding, error, warning
from .recipe import declared_output, find_recipes
from .refs import StageRef, find_recorded_input
from .units import units_problem


def usd_validators(stage: Usd.Stage, file: str, expected_missing: Set[str] = frozenset()) -> list[Finding]:
    """UsdValidation's findings; ``expected_missing`` are asset paths that may not exist
    yet (a recipe's output), so an "unresolvable dependency" on them is not a problem."""
    theirs = [
        v for v in UsdValidation.ValidationRegistry().GetOrLoadAllValidators() if not v.GetMetadata().name.startswith(VALIDATOR_PREFIX)
    ]
    ctx = UsdValidation.ValidationContext(theirs)
    out = []
    try:
        with quiet_native_stderr():
            errors = ctx.Validate(stage)
    except Tf.ErrorException as e:  # e.g. an asset the stage points at is a folder or a corrupt file
        return [error("UsdValidation", file, "/", f"UsdValidation could not run: {usd_error_text(e)}")]
    for err in errors:
        if any(m in err.GetMessage() for m in expected_missing):
            continue
        sites = [str(s.GetPrim().GetPath()) for s in err.GetSites() if s.GetPrim()]
        if err.GetType() == UsdValidation.ValidationErrorType.None_:
            continue
        found = warning if err.GetType() == UsdValidation.ValidationErrorType.Warn else error
        out.append(found(f"UsdValidation:{err.GetName()}", file, sites[0] if sites else "/", err.GetMessage()))
    # UsdValidation runs its validators in parallel, so its errors come in any order: sorted, the
    # same stage gives the same findings in the same order (pipelines diff this output)
    return sorted(out, key=lambda f: (f.severity != "error", f.check, f.prim, f.message))


def _overlay_target(stage: Usd.Stage, file: str) -> str | None:
    """For an overlay blendsynth wrote (only ``over``s, with provenance): the sculpt's file it goes over."""
    layer = stage.GetRootLayer()
    prims = layer.rootPrims
    data = layer.customLayerData.get(tokens.PROVENANCE_KEY)
    if not prims or any(p.specifier != Sdf.SpecifierOver for p in prims) or not data:
        return None
    target = dict(data).get("inputs", {}).get("target")
    found = find_recorded_input(target, file) if target else None
    return StageRef.parse(found).file if found else None


def _composed_over(overlay: Usd.Stage, file: str, target: str) -> Usd.Stage:
    """The overlay sublayered over its sculpt, as a user composes it (root metadata from the overlay)."""
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.subLayerPaths = [os.path.abspath(file), os.path.abspath(target)]
    src = overlay.GetRootLayer()
    for key in ("defaultPrim", UsdGeom.Tokens.upAxis, UsdGeom.Tokens.metersPerUnit):
        if src.pseudoRoot.HasInfo(key):
            layer.pseudoRoot.SetInfo(key, src.pseudoRoot.GetInfo(key))
    with quiet_native_stderr(), crate_files_read_not_mapped():
        return Usd.Stage.Open(layer)


def validate_stage(arg: str) -> list[Finding]:
    """All findings for the stage ``arg`` (file, optionally :/prim to restrict the mesh checks).

    An overlay blendsynth wrote is checked as it is used: composed over the
    sculpt its provenance names.
    """
    ref = StageRef.parse(arg)
    stage = open_stage(ref.file)
    target = _overlay_target(stage, ref.file)
    if target:
        stage = _composed_over(stage, ref.file, target)
    recipes = find_recipes(stage)
    outputs = {o for o in (declared_output(p) for p in recipes) if o}
    root = stage.GetPrimAtPath(ref.prim) if ref.prim else stage.GetPseudoRoot()
    if not root:
        raise BlendsynthError(f"{ref.file}: no prim at {ref.prim}")
    findings = _stage_findings(stage, ref.file, root, outputs, bool(recipes))
    if ref.prim:  # findings about other prims are not this prim's (stage-wide ones are)
        keep = (f"{ref.file}:/", f"{ref.file}:{ref.prim}")
        findings = [f for f in findings if f.where == keep[0] or f.where.startswith(keep[1])]
    meshes = 0
    for prim in Usd.PrimRange(root):
        if prim.IsA(UsdGeom.Mesh):
            meshes += 1
            findings += check_mesh(prim, ref.file)
    if not meshes:
        findings.append(warning("mesh", ref.file, str(root.GetPath()), "no Mesh here: nothing blendsynth can use as a character"))
    findings += check_recipes(stage, ref.file, root)
    return findings


def _stage_findings(stage: Usd.Stage, file: str, root: Usd.Prim, outputs: Set[str], recipes: bool) -> list[Finding]:
    """The stage-wide findings: UsdValidation's, a preview's, the units', the composition's at ``root``."""
    findings = usd_validators(stage, file, outputs)
    provenance = stage.GetRootLayer().customLayerData.get(tokens.PROVENANCE_KEY)
    if provenance is not None and "preview" in dict(provenance):
        findings.append(
            warning(
                "preview",
                file,
                "/",
                "a preview written by a quick warm solve (blendsynth watch, Session.solve), not the exact "
                "result; wait for watch's exact result or run blendsynth synth before publishing it",
            )
        )
    if recipes:  # a recipe stage is a job file (a crowd of recipes), not an asset: no defaultPrim is needed
        findings = [f for f in findings if f.check != "UsdValidation:MissingDefaultPrim"]
    bad_units = units_problem(UsdGeom.GetStageMetersPerUnit(stage), UsdGeom.GetStageUpAxis(stage))
    if bad_units:
        findings.append(error("units", file, "/", bad_units))
    said = {f.message.strip() for f in findings}  # UsdValidation reports most composition errors already
    findings += [
        error("composition", file, str(root.GetPath()), e) for e in composition_errors(stage, root.GetPath()) if e.strip() not in said
    ]
    return findings


VALIDATOR_PREFIX = "blendsynth:"
VALIDATOR_KEYWORD = "blendsynth"
_registered = False


def _as_errors(stage: Usd.Stage, findings: list[Finding]) -> list[UsdValidation.ValidationError]:
    out = []
    for f in findings:
        kind = UsdValidation.ValidationErrorType.Error if f.is_error else UsdValidation.ValidationErrorType.Warn
        site = UsdValidation.ValidationErrorSite(stage, Sdf.Path(f.prim))
        out.append(UsdValidation.ValidationError(f.check, kind, [site], f.message))
    return out


def _mesh_task(prim: Usd.Prim, time_range: UsdValidation.TimeRange) -> list[UsdValidation.ValidationError]:
    if not prim.IsA(UsdGeom.Mesh):
        return []
    stage = prim.GetStage()
    return _as_errors(stage, check_mesh(prim, stage.GetRootLayer().identifier))


def _recipe_task(stage: Usd.Stage, time_range: UsdValidation.TimeRange) -> list[UsdValidation.ValidationError]:
    return _as_errors(stage, check_recipes(stage, stage.GetRootLayer().identifier, stage.GetPseudoRoot()))


def register_validators() -> None:
    """Register blendsynth's checks with UsdValidation (keyword "blendsynth"), so any
    tool in the process can run them: ``GetOrLoadValidatorsByName`` or by keyword."""
    global _registered
    if _registered:
        return
    reg = UsdValidation.ValidationRegistry()
    if not reg.HasValidator(f"{VALIDATOR_PREFIX}MeshData"):
        reg.RegisterPrimValidator(
            UsdValidation.ValidatorMetadata(
                name=f"{VALIDATOR_PREFIX}MeshData",
                keywords=[VALIDATOR_KEYWORD],
                schemaTypes=["UsdGeomMesh"],
                doc="Topology, finite points, primvar lengths, blend shape data and blendsynth result primvars of a Mesh.",
            ),
            _mesh_task,
        )
    if not reg.HasValidator(f"{VALIDATOR_PREFIX}Recipes"):
        reg.RegisterStageValidator(
            UsdValidation.ValidatorMetadata(
                name=f"{VALIDATOR_PREFIX}Recipes",
                keywords=[VALIDATOR_KEYWORD],
                doc="Every BlendsynthRecipeAPI prim names >= 2 existing training characters whose meshes and topology agree with the target's.",
            ),
            _recipe_task,
        )
    _registered = True


def format_findings(arg: str, findings: list[Finding]) -> str:
    """The text ``validate`` prints: a line per finding, then the count."""
    if not findings:
        return f"{arg}: no problems found\n"
    errors = sum(f.is_error for f in findings)
    lines = [f.line() for f in findings]
    lines.append(f"{arg}: {errors} error(s), {len(findings) - errors} warning(s)")
    return "\n".join(lines) + "\n"
