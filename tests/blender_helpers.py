"""Characters as Blender makes them, for the tests: built and exported by Blender itself (the
``bpy`` wheel of blendsynth[blender], run in a subprocess by bpy_steps.py).

An avatar is the procedural face split the way an artist models one: ``Head`` (the face),
``Teeth`` (a box behind the mouth) and ``EyeL`` / ``EyeR``, each its own object placed by its
own location, each with shape keys (the face: jawOpen, smile, browRaise; the teeth: jawOpen;
the eyes: lookLeft). Blender's units: metres, Z up.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import procedural
from blendsynth.geometry.topology import Topology

HERE = os.path.dirname(os.path.abspath(__file__))
STEPS = os.path.join(HERE, "bpy_steps.py")

#: bpy exists for one Python per Blender release (4.2 LTS: Python 3.11 only)
HAVE_BPY = importlib.util.find_spec("bpy") is not None
needs_bpy = pytest.mark.skipif(
    not HAVE_BPY,
    reason=f"bpy (Blender 4.2 as a Python module, blendsynth[blender]) is not installed in this Python {sys.version_info.major}."
    f"{sys.version_info.minor}; it exists for Python 3.11 only: pip install -e '.[blender]' there",
)

#: the procedural face is in centimetres, Y up; Blender's are metres, Z up: (x, y, z) -> 0.01 (x, -z, y)
TO_BLENDER = 0.01 * np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
FACE_KEYS = ("jawOpen", "smile", "browRaise")


def run_bpy(step: str, arg: str, env: dict | None = None, isolated: bool = False) -> str:
    """Run one step of bpy_steps.py in a fresh Blender (this Python, which has bpy); its stdout.
    ``isolated``: without site-packages (``-S``), only ``env``'s PYTHONPATH."""
    cmd = [sys.executable, *(["-S"] if isolated else []), STEPS, step, arg]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if res.returncode:
        raise AssertionError(f"Blender step {step} failed:\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}")
    return res.stdout


def step_json(stdout: str, tag: str) -> dict:
    """The JSON a bpy step printed on its line starting with ``tag``."""
    line = next(l for l in stdout.splitlines() if l.startswith(f"{tag} "))
    return json.loads(line.split(" ", 1)[1])


def bpy_spec_step(steps: str, tmp_path, step: str, spec: dict) -> dict:
    """Run step ``step`` of the bpy steps script ``steps`` with ``spec`` (written as JSON into
    ``tmp_path``) in a fresh Blender; the JSON it printed on its ``BLENDSYNTH_<STEP>`` line."""
    path = tmp_path / f"{step}.json"
    path.write_text(json.dumps(spec))
    res = subprocess.run([sys.executable, steps, step, str(path)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    return step_json(res.stdout, f"BLENDSYNTH_{step.upper()}")


#: the top-level modules (and their shared-library folders) of what Blender's Python ships
BLENDER_MODULES = (
    "bpy",
    "numpy",
    "numpy.libs",
    "requests",
    "urllib3",
    "idna",
    "certifi",
    "charset_normalizer",
    "zstandard",
    "Cython",
    "cython.py",
)


def blender_python_env(folder) -> dict:
    """An environment whose Python sees only bpy and what Blender's own Python ships (numpy,
    requests, zstandard, ...: blendsynth.hosts.blender.extension.BLENDER_SHIPS), as inside Blender: run
    with ``isolated=True``. Blender's user folders (extensions, preferences) go under ``folder``."""
    site = os.path.dirname(importlib.util.find_spec("bpy").submodule_search_locations[0])
    path = os.path.join(folder, "site")
    os.makedirs(path, exist_ok=True)
    for name in BLENDER_MODULES:
        if os.path.exists(os.path.join(site, name)):
            os.symlink(os.path.join(site, name), os.path.join(path, name))
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "BLENDER_", "PXR_"))}
    env.update(PYTHONPATH=path, BLENDER_USER_RESOURCES=os.path.join(folder, "blender"), PYTHONNOUSERSITE="1")
    return env


def published_as_the_command_line(folder, target: str, training: list[str], convert_units: bool = True) -> None:
    """Publish's ``Hero.usdc`` and ``Hero.recipe.usda`` in ``folder`` (a pathlib.Path) are the bytes
    `blendsynth synth` of ``target`` (the sculpt it wrote beside them) and ``training`` writes to the
    same paths; `blendsynth convert` of the recipe (the farm) writes the asset's bytes again."""
    from usd_helpers import run_cli

    published = {f: (folder / f).read_bytes() for f in ("Hero.usdc", "Hero.recipe.usda")}
    for f in published:
        (folder / f).unlink()
    res = run_cli(
        "synth", "--target", target, "--training", *training, "--output", str(folder / "Hero.usdc"),
        "--save-recipe", str(folder / "Hero.recipe.usda"), *(["--convert-units"] if convert_units else []), "--quiet",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert {f: (folder / f).read_bytes() for f in published} == published
    (folder / "Hero.usdc").unlink()
    res = run_cli("convert", str(folder / "Hero.recipe.usda"), "--quiet")
    assert res.returncode == 0, res.stderr
    assert (folder / "Hero.usdc").read_bytes() == published["Hero.usdc"]


def inspect_in_blender(path: str) -> dict:
    """What Blender's USD importer makes of a stage: {"meshes": {...}, "armatures": {...}}."""
    line = next(l for l in run_bpy("inspect", path).splitlines() if l.startswith("BLENDSYNTH_INSPECT "))
    return json.loads(line.split(" ", 1)[1])


def mesh_shapes(stage, mesh) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(neutral (n, 3), {blend shape: (n, 3) offsets}) of a result's Mesh prim, in its stage's numbers."""
    from pxr import UsdGeom, UsdSkel

    neutral = np.asarray(UsdGeom.Mesh(mesh).GetPointsAttr().Get(), dtype=np.float64)
    binding = UsdSkel.BindingAPI(mesh)
    offsets = {}
    for name, target in zip(binding.GetBlendShapesAttr().Get(), binding.GetBlendShapeTargetsRel().GetTargets()):
        bs = UsdSkel.BlendShape(stage.GetPrimAtPath(target))
        dense = np.zeros_like(neutral)
        idx = bs.GetPointIndicesAttr().Get()
        values = np.asarray(bs.GetOffsetsAttr().Get(), dtype=np.float64)
        if idx:
            dense[np.asarray(idx, dtype=np.int64)] = values
        else:
            dense[:] = values
        offsets[str(name)] = dense
    return neutral, offsets


def _part(topo: Topology, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
    """The faces of ``topo`` on points lo..hi-1, renumbered from 0."""
    starts = topo.face_starts
    mask = (topo.face_indices[starts] >= lo) & (topo.face_indices[starts] < hi)
    counts = topo.face_counts[mask]
    idx = np.concatenate([topo.face_indices[s : s + c] for s, c in zip(starts[mask], counts)]) - lo
    return counts, idx


def _teeth(p: np.ndarray, open_amount: float = 0.0) -> np.ndarray:
    """(8, 3) a box behind the mouth, sized by the face's width; jawOpen lowers its front."""
    width, height, depth = p[:3]
    centre = np.array([0.0, 0.5 * height * procedural.MOUTH_V, 0.55 * depth])
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    box = centre + corners * np.array([0.18 * width, 0.04 * height, 0.1 * depth])
    box[:, 1] -= open_amount * 0.05 * height * (corners[:, 2] > 0)
    return box


TEETH_COUNTS = np.full(6, 4)
TEETH_INDICES = np.array([0, 1, 3, 2, 4, 6, 7, 5, 0, 4, 5, 1, 2, 3, 7, 6, 0, 2, 6, 4, 1, 5, 7, 3])


def avatar_scene(layout, p: np.ndarray, *, shape_keys: bool = True, rigged: bool = False) -> dict[str, np.ndarray]:
    """The arrays bpy_steps.build makes an avatar of (see the module docstring): its neutral from
    proportions ``p`` (6,), its shape keys when ``shape_keys`` (a sculpt has none), and when
    ``rigged`` an armature ``Rig`` that skins every object (``avatar_rig``)."""
    topo = layout.topology
    n_face = len(layout.uv)
    neutral = procedural.character_points(layout, p)
    shapes = {e: procedural.expression_points(layout, p, e) for e in (*FACE_KEYS, "lookLeft")}
    eye_l, eye_r = (np.flatnonzero(layout.eyeball == side) for side in (0, 1))
    parts = {
        "Head": (neutral[:n_face], *_part(topo, 0, n_face), {e: shapes[e][:n_face] for e in FACE_KEYS}),
        "EyeL": (neutral[eye_l], *_part(topo, eye_l[0], eye_l[-1] + 1), {"lookLeft": shapes["lookLeft"][eye_l]}),
        "EyeR": (neutral[eye_r], *_part(topo, eye_r[0], eye_r[-1] + 1), {"lookLeft": shapes["lookLeft"][eye_r]}),
        "Teeth": (_teeth(p), TEETH_COUNTS, TEETH_INDICES, {"jawOpen": _teeth(p, 1.0)}),
    }
    out: dict[str, np.ndarray] = {"objects": np.array(list(parts))}
    for name, (pts, counts, indices, keys) in parts.items():
        world = pts @ TO_BLENDER.T
        location = world.mean(axis=0) if name != "Head" else np.zeros(3)  # the eyes and teeth placed by their objects
        out[f"{name}.points"] = world - location
        out[f"{name}.counts"], out[f"{name}.indices"] = counts, indices
        out[f"{name}.location"] = location
        if shape_keys:
            for e, moved in keys.items():
                out[f"{name}.key.{e}"] = moved @ TO_BLENDER.T - location
    if rigged:
        out.update(avatar_rig({name: parts[name][0] @ TO_BLENDER.T for name in parts}))
    return out


#: the avatar's armature: (bone, parent or "") in the order Blender makes them
AVATAR_BONES = (("Neck", ""), ("Head", "Neck"), ("Jaw", "Head"), ("EyeL", "Head"), ("EyeR", "Head"))


def avatar_rig(world: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """An armature placed by the avatar's proportions (``world``: each object's (n, 3) world points)
    and its skin: the face weighted smoothly from the neck up (the jaw below the mouth), the
    teeth to the jaw, each eye to its bone. The .npz keys ``bones``, ``bone.B.head`` / ``.tail`` /
    ``.parent`` and ``NAME.group.B`` ((n,) weights)."""
    face = world["Head"]
    lo, hi = face[:, 2].min(), face[:, 2].max()
    height, y = hi - lo, face[:, 1].min()  # the face looks down -Y: its front
    mouth = world["Teeth"][:, 2].mean()
    places = {
        "Neck": ((0.0, 0.0, lo), (0.0, 0.0, lo + 0.3 * height)),
        "Head": ((0.0, 0.0, lo + 0.3 * height), (0.0, 0.0, hi)),
        "Jaw": ((0.0, 0.0, mouth + 0.1 * height), (0.0, y, lo + 0.1 * height)),
        "EyeL": (world["EyeL"].mean(axis=0), world["EyeL"].mean(axis=0) + (0.0, -0.02, 0.0)),
        "EyeR": (world["EyeR"].mean(axis=0), world["EyeR"].mean(axis=0) + (0.0, -0.02, 0.0)),
    }
    out: dict[str, np.ndarray] = {"bones": np.array([b for b, _ in AVATAR_BONES])}
    for bone, parent in AVATAR_BONES:
        out[f"bone.{bone}.head"], out[f"bone.{bone}.tail"] = (np.asarray(x, dtype=np.float64) for x in places[bone])
        out[f"bone.{bone}.parent"] = np.array(parent)
    t = (face[:, 2] - lo) / height
    neck = np.clip(1.0 - t / 0.3, 0.0, 1.0)
    jaw = np.where(face[:, 2] < mouth, 0.8, 0.0) * (1.0 - neck)
    out.update({"Head.group.Neck": neck, "Head.group.Jaw": jaw, "Head.group.Head": 1.0 - neck - jaw})
    out["Teeth.group.Jaw"] = np.ones(len(world["Teeth"]))
    out["EyeL.group.EyeL"], out["EyeR.group.EyeR"] = np.ones(len(world["EyeL"])), np.ones(len(world["EyeR"]))
    return out


def avatar_files(
    folder, params: np.ndarray, sculpt: np.ndarray | None = None, *, rigged: bool = False
) -> tuple[dict[str, str], str | None]:
    """The .npz scenes of one avatar per row of ``params`` ({name: file}; ``rigged``: each skinned to
    its armature) and of the sculpt (``sculpt`` (6,), without shape keys or rig; None if not given),
    for bpy_steps.build."""
    layout = procedural.face_layout(16, 16, eyeballs=True, sphere_res=5)
    scenes = {f"avatar{k}": avatar_scene(layout, p, rigged=rigged) for k, p in enumerate(params)}
    if sculpt is not None:
        scenes["sculpt"] = avatar_scene(layout, sculpt, shape_keys=False)
    files = {}
    for name, arrays in scenes.items():
        files[name] = os.path.join(folder, f"{name}.npz")
        np.savez(files[name], **arrays)
    return {k: v for k, v in files.items() if k != "sculpt"}, files.get("sculpt")


def export_avatars(folder, params: np.ndarray, sculpt: np.ndarray | None = None, *, rigged: bool = False) -> tuple[list[str], str | None]:
    """Blender's own USD exports of one avatar per row of ``params`` (``rigged``: skinned to an
    armature) and of the sculpt ``sculpt`` (6,), without shape keys: (the characters' files, the
    sculpt's file or None)."""
    characters, sculpt_npz = avatar_files(folder, params, sculpt, rigged=rigged)
    npzs = [*characters.values(), *([sculpt_npz] if sculpt_npz else [])]
    spec = [{"npz": npz, "out": npz[: -len(".npz")] + ".usdc"} for npz in npzs]
    spec_path = os.path.join(folder, "scenes.json")
    with open(spec_path, "w") as f:
        json.dump(spec, f)
    run_bpy("export", spec_path)
    files = [s["out"] for s in spec]
    return (files[:-1], files[-1]) if sculpt is not None else (files, None)
