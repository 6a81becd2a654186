"""Between Blender's scene and the job's stages.

The sculpt (and a training collection's characters) are read from their meshes with
``foreach_get`` into plain character stages (``stage.arrays``: world space, Z up, meshes named
as their objects without Blender's ``.001``); the result comes back through Blender's own USD
importer (``bpy.ops.wm.usd_import``, as File > Import > USD brings it), then goes into the result
object in place: its mesh's points, shape keys and attributes are set with ``foreach_set``, so
the object, its modifiers, its materials and the keys' drivers stay, and undo restores it.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import os
import re
from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence

import bpy
import numpy as np

from ...errors import InputError
from ...log import LOGGER
from ...stage import tokens
from ...stage.arrays import InbetweenArrays, MeshArrays, SkeletonArrays, write_character
from ...stage.files import native_output_dropped
from ...stage.library import LibraryCharacter, folder_characters


def base_name(name: str) -> str:
    """A Blender name without the ``.001`` Blender adds to keep names unique: meshes are matched
    across characters by name, and every character's head cannot be called ``Head`` in one file."""
    return re.sub(r"\.\d{3}$", "", name)


#: the custom property of a result's mesh naming the character's mesh it is (``Head``, ``EyeL``):
#: its object is named after the result (``Head_blendsynth_EyeL``), never as the sculpt's meshes
PART_MARK = "blendsynth_part"


def part_of(obj: bpy.types.Object) -> str:
    """The character's mesh a result's mesh object is (``PART_MARK``; else its name without ``.001``)."""
    return str(obj.get(PART_MARK) or base_name(obj.name))


def name_parts(result: bpy.types.Object) -> None:
    """The meshes under a result of several meshes named ``<result>_<part>`` (objects and meshes),
    each marked with its part (``PART_MARK``): Blender's importer names them as the sculpt's
    (``Head.001``), which the outliner cannot tell apart."""
    for obj in [o for o in result.children_recursive if o.type == "MESH"]:
        part = part_of(obj)
        obj[PART_MARK] = part
        obj.name = obj.data.name = f"{result.name}_{part}"


def stem(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]", "_", name) or "character"


def _world(points: np.ndarray, world: np.ndarray) -> np.ndarray:
    return points @ world[:3, :3].T + world[:3, 3]


def _faces(mesh) -> tuple[np.ndarray, np.ndarray]:
    counts = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", counts)
    indices = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", indices)
    return counts, indices


def _co(data, n: int) -> np.ndarray:
    """(n, 3) float64 points of a shape key, or of a mesh's vertices (``mesh.vertices``): read
    through ``ShapeKey.points`` and the ``position`` attribute, Blender's raw-array paths
    (``ShapeKey.data`` and ``vertices`` convert point by point, tens to a hundred times slower;
    decision 022 has the figures)."""
    co = np.empty(3 * n, dtype=np.float32)
    if isinstance(data, bpy.types.ShapeKey):
        data.points.foreach_get("co", co)
    elif isinstance(data, bpy.types.Mesh):
        data.attributes["position"].data.foreach_get("vector", co)
    else:
        data.foreach_get("co", co)
    return co.reshape(n, 3).astype(np.float64)


def mesh_arrays(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph, *, shape_keys: bool) -> MeshArrays:
    """One mesh object in world space: a character's (its basis and every shape key), or a
    sculpt's (``shape_keys=False``: the mesh as the viewport shows it, modifiers and key mix applied)."""
    mesh = obj.data
    n = len(mesh.vertices)
    if not n:
        what = f"the training character's mesh {obj.name!r}" if shape_keys else f"the sculpt {obj.name!r}"
        raise InputError(f"{what} has no points; choose a mesh object of the training characters' topology")
    world = np.array(obj.matrix_world)
    counts, indices = _faces(mesh)
    if shape_keys:
        keys = mesh.shape_keys
        basis = _co(keys.reference_key if keys else mesh, n)
        shapes = {name: _world(co, world) for name, co in key_shapes(obj, basis).items()}
        return MeshArrays(name=part_of(obj), points=_world(basis, world), face_counts=counts, face_indices=indices, shapes=shapes)
    return MeshArrays(name=part_of(obj), points=shown_points(obj, depsgraph), face_counts=counts, face_indices=indices)


def key_shapes(obj: bpy.types.Object, basis: np.ndarray) -> Mapping[str, np.ndarray]:
    """{shape key: (n, 3) object-space points} of a training character's mesh object: each key as
    Blender shows it at value 1 alone, ``basis + (key - its relative key) * its vertex group's
    weights``. Muted keys, and the inbetween keys blendsynth makes (``EXPR/NAME``, driven by their
    expression's key: no expression of their own), are left out, named in one warning (``LOGGER``)."""
    keys = obj.data.shape_keys
    if keys is None:
        return {}
    n = len(basis)
    names = {k.name for k in keys.key_blocks}
    shapes, left_out = {}, []
    for k in keys.key_blocks:
        if k == keys.reference_key:
            continue
        if k.mute or ("/" in k.name and k.name.split("/", 1)[0] in names):
            left_out.append(k.name)
            continue
        co = _co(k, n)
        if k.relative_key != keys.reference_key and k.relative_key != k:
            co = basis + co - _co(k.relative_key, n)
        if k.vertex_group:
            co = basis + (co - basis) * group_weights(obj, k.vertex_group)[:, None]
        shapes[k.name] = co
    if left_out:
        LOGGER.warning(
            f"the training character's mesh {obj.name!r} leaves out its shape keys {', '.join(left_out)}: "
            "muted, or inbetweens of another key (EXPR/NAME), which are no expression of their own"
        )
    return shapes


def group_weights(obj: bpy.types.Object, name: str) -> np.ndarray:
    """(n,) the weights of vertex group ``name`` of mesh object ``obj`` (0 where it has none, all 0
    when it has no such group, as Blender reads a key's missing group)."""
    weights = np.zeros(len(obj.data.vertices))
    group = obj.vertex_groups.get(name)
    if group is None:
        return weights
    for v in obj.data.vertices:  # Blender reads vertex-group weights per vertex only
        for g in v.groups:
            if g.group == group.index:
                weights[v.index] = g.weight
    return weights


def shown_points(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> np.ndarray:
    """(n, 3) world-space points of mesh object ``obj`` as the viewport shows it (modifiers and
    shape-key mix applied), at its own topology: under a Subdivision or Multires modifier, its
    cage (``cage_points``); an InputError when another modifier changes the number of points."""
    n = len(obj.data.vertices)
    if any(m.type in SUBDIVIDING and m.show_viewport for m in obj.modifiers):
        points = cage_points(obj, depsgraph)
    else:
        points = _evaluated(obj, depsgraph)
    if len(points) != n:
        others = [m.name for m in obj.modifiers if m.show_viewport and m.type not in SUBDIVIDING]
        raise InputError(
            f"the sculpt {obj.name!r} shows {len(points)} points with its modifiers but its mesh has {n}; "
            f"apply or disable the modifiers that change its topology ({', '.join(others) or 'none but Subdivision and Multires'})"
        )
    return _world(points, np.array(obj.matrix_world))


#: the modifiers a sculpt is read through at its own topology (``cage_points``): a Subdivision's
#: cage is the mesh without it, a Multires' sculpt is its displacement at the base mesh's points
SUBDIVIDING = ("SUBSURF", "MULTIRES")


def _evaluated(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> np.ndarray:
    """(m, 3) object-space points of ``obj`` as ``depsgraph`` evaluates it."""
    evaluated = obj.evaluated_get(depsgraph)
    shown = evaluated.to_mesh()
    try:
        return _co(shown, len(shown.vertices))
    finally:
        evaluated.to_mesh_clear()


def cage_points(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> np.ndarray:
    """(n, 3) object-space points of a sculpt under Subdivision / Multires modifiers, at its own
    (the training) topology.

    The cage is ``obj`` evaluated without those modifiers (its shape keys and other modifiers
    applied). A Multires sculpt also keeps its displacement at the base points: Blender's
    subdivided mesh starts with the base mesh's n points (where its limit surface passes them),
    and a Multires without displacement is a Subdivision of its levels on the limit surface, so
    ``cage + top[:n] - smooth[:n]`` (``top``: the Multires at its top level, where the sculpting
    is; ``smooth``: that Subdivision instead) is the cage moved as the sculpt moved the surface
    there, exactly the cage when nothing is sculpted, whatever level the viewport or Sculpt Mode
    shows. All three are temporary objects sharing ``obj``'s mesh, in object mode, removed after;
    the artist's object, its modifiers and its mesh are never changed."""
    n = len(obj.data.vertices)
    multires = any(m.type == "MULTIRES" and m.show_viewport and m.total_levels for m in obj.modifiers)
    stand_ins = [_stand_in(obj, depsgraph.scene, way) for way in (("cage", "top", "smooth") if multires else ("cage",))]
    try:
        depsgraph.update()
        points, *sculpted = [_evaluated(o, depsgraph) for o in stand_ins]
        if sculpted and len(points) == n:
            top, smooth = sculpted
            if len(top) != len(smooth) or len(top) < n:
                raise InputError(
                    f"the sculpt {obj.name!r}: its Multires has {len(top)} points at its top level where a Subdivision of "
                    f"its levels has {len(smooth)}; apply its base (or its modifiers after it) and try again"
                )
            points = points + top[:n] - smooth[:n]
        return points
    finally:
        for stand_in in stand_ins:
            bpy.data.objects.remove(stand_in, do_unlink=True)


def _stand_in(obj: bpy.types.Object, scene: bpy.types.Scene, way: str) -> bpy.types.Object:
    """A temporary copy of ``obj`` (sharing its mesh) in ``scene``, without its Subdivision
    modifiers, and its shown Multires modifiers: removed (``way`` "cage"), at their top level
    ("top"), or each replaced, in place, by a Subdivision of those levels on the limit surface, with
    its quality and boundary ("smooth")."""
    copy = obj.copy()
    scene.collection.objects.link(copy)
    for k, m in reversed(list(enumerate(copy.modifiers))):
        if m.type == "SUBSURF" or (m.type == "MULTIRES" and (way == "cage" or not m.show_viewport)):
            copy.modifiers.remove(m)
        elif m.type == "MULTIRES" and way == "top":
            m.levels = m.total_levels
        elif m.type == "MULTIRES":
            levels, quality, boundary, creases = m.total_levels, m.quality, m.boundary_smooth, m.use_creases
            copy.modifiers.remove(m)
            sub = copy.modifiers.new("blendsynth_smooth", "SUBSURF")
            sub.levels, sub.quality, sub.boundary_smooth, sub.use_creases, sub.use_limit_surface = levels, quality, boundary, creases, True
            copy.modifiers.move(len(copy.modifiers) - 1, k)
    return copy


def all_meshes(obj: bpy.types.Object) -> list[bpy.types.Object]:
    """Every mesh of the sculpt: the object itself when a mesh, and the meshes under it, by name."""
    found = [obj] if obj.type == "MESH" else []
    found += [o for o in obj.children_recursive if o.type == "MESH"]
    if not found:
        raise InputError(f"the sculpt {obj.name!r} is a {obj.type.lower()} object with no mesh under it; choose a mesh object")
    return sorted(found, key=lambda o: o.name)


def split_sculpt(obj: bpy.types.Object, parts: Collection[str] | None) -> tuple[list[bpy.types.Object], list[bpy.types.Object]]:
    """(the sculpt's parts, its meshes left out). A sculpt of one mesh is that mesh. Of several
    (a head with its eyes and teeth under it, or an Empty holding them), its parts are the meshes
    named as a training character's (``parts``: their names; Blender's ``.001`` left out), the
    others (hair, a prop) are left out; with no mesh so named (a library of one mesh per
    character, named otherwise), a sculpt that is a mesh is that mesh alone. None: every mesh is a part."""
    meshes = all_meshes(obj)
    if parts is None or len(meshes) == 1:
        return meshes, []
    chosen = [o for o in meshes if stem(base_name(o.name)) in parts]
    if not chosen and obj.type == "MESH":
        chosen = [obj]
    if not chosen:
        raise InputError(
            f"the sculpt {obj.name!r} has no mesh named as the training characters' ({', '.join(sorted(parts))}); name its meshes as theirs"
        )
    return chosen, [o for o in meshes if o not in chosen]


def _names(obj: bpy.types.Object) -> set[str]:
    """What a mesh object may be called in a stage: its name or its mesh's, without Blender's ``.001``
    (Blender's importer names an object after the Xform above a Mesh, its mesh after the Mesh)."""
    return {stem(base_name(obj.name)), stem(base_name(obj.data.name))}


def _is_for(obj: bpy.types.Object, path: str) -> bool:
    """Whether mesh object ``obj`` is the mesh a training character has at ``path`` (``Head/Head``):
    named as its Mesh prim, or as the Xform right above it."""
    parts = path.split("/")
    return bool(_names(obj) & set(parts[-2:]))


def placed_meshes(
    sculpt: bpy.types.Object,
    objects: list[bpy.types.Object],
    mesh_paths: Sequence[str] = (),
    leave_out: frozenset[bpy.types.Object] = frozenset(),
) -> list[tuple[bpy.types.Object, str]]:
    """The sculpt's mesh objects, each with the name it is written under, in the order the job
    reads them, of its parts ``objects`` (``split_sculpt``). Without ``mesh_paths`` (a collection's
    characters, written by name): the parts by name. With the training characters' mesh paths (a folder of
    Blender's exports: ``Head/Head``, ``EyeL/EyeL``): each written at the path it is named for, so
    the job pairs the sculpt's meshes with the characters' by their paths (stage.load); the
    meshes the sculpt lacks are taken from beside it (Blender imports a sculpt of several meshes as
    objects side by side, not under one), never from ``leave_out`` (the result)."""
    objects = list(objects)
    if mesh_paths and len(objects) < len(mesh_paths):
        objects += _beside(sculpt, mesh_paths, objects, leave_out)
    pairs = {p: [o for o in objects if _is_for(o, p)] for p in mesh_paths}
    if not mesh_paths or any(len(m) != 1 for m in pairs.values()) or len({m[0] for m in pairs.values()}) != len(objects):
        return [(o, base_name(o.name)) for o in objects]  # named as they are: the job says what does not match
    return sorted(((m[0], p) for p, m in pairs.items()), key=lambda pair: pair[1])


def _beside(
    sculpt: bpy.types.Object, mesh_paths: Sequence[str], have: Sequence[bpy.types.Object], leave_out: frozenset[bpy.types.Object]
) -> list[bpy.types.Object]:
    """The mesh objects beside ``sculpt`` (in its collections, with its parent) named for the
    training meshes ``have`` lacks; an InputError when two could be the same mesh."""
    nearby = {
        o
        for c in sculpt.users_collection
        for o in c.objects
        if o.type == "MESH" and o.parent == sculpt.parent and o not in have and o not in leave_out
    }
    found = []
    for path in [p for p in mesh_paths if not any(_is_for(o, p) for o in have)]:
        could = sorted((o for o in nearby if _is_for(o, path)), key=lambda o: o.name)
        if len(could) > 1:
            raise InputError(
                f"the sculpt {sculpt.name!r} has no {path.rsplit('/', 1)[-1]} mesh under it and {len(could)} beside it "
                f"({', '.join(o.name for o in could)}); parent the sculpt's meshes to one object and choose that"
            )
        found += could
    return found


def write_scene_character(
    context: bpy.types.Context,
    objects: Sequence[bpy.types.Object],
    path: str,
    name: str,
    meters_per_unit: float,
    *,
    shape_keys: bool,
    mesh_names: Sequence[str] | None = None,
) -> str:
    """The meshes ``objects`` as one character stage (``stage.arrays``), Z up, in ``meters_per_unit``;
    a character's (``shape_keys``) with the armature that deforms them as its Skeleton, a sculpt's
    (not ``shape_keys``) marked as blendsynth's own file. ``mesh_names``: each object's name (or
    path) in the stage (default: the object's name)."""
    depsgraph = context.evaluated_depsgraph_get()
    meshes = [mesh_arrays(o, depsgraph, shape_keys=shape_keys) for o in objects]
    if mesh_names is not None:
        meshes = [dataclasses.replace(m, name=n) for m, n in zip(meshes, mesh_names)]
    twice = sorted({m.name for m in meshes if [x.name for x in meshes].count(m.name) > 1})
    if twice:
        raise InputError(f"{name}: two meshes are both named {twice[0]!r} (Blender's .001 left out); name them apart")
    rig = armature_of(objects, name) if shape_keys else None
    skeleton = skeleton_arrays(rig) if rig is not None else None
    if skeleton is not None:
        meshes = [dataclasses.replace(m, skin=skin_arrays(o, skeleton.joints)) for m, o in zip(meshes, objects)]
    return write_character(path, name, meshes, up_axis="Z", meters_per_unit=meters_per_unit, rig=skeleton, sculpt=not shape_keys)


def armature_of(objects: Sequence[bpy.types.Object], name: str) -> bpy.types.Object | None:
    """The armature object the meshes ``objects`` are deformed by (their Armature modifiers'), or None."""
    rigs = {m.object for o in objects for m in o.modifiers if m.type == "ARMATURE" and m.object is not None}
    if len(rigs) > 1:
        raise InputError(
            f"{name}: its meshes are deformed by {len(rigs)} armatures ({', '.join(sorted(r.name for r in rigs))}); "
            "blendsynth places one rig per character: skin every mesh to one armature"
        )
    return next(iter(rigs), None)


def place_bones(context: bpy.types.Context, rig: bpy.types.Object, heads: Mapping[str, np.ndarray]) -> None:
    """Move the bones of armature object ``rig`` named in ``heads`` to start at ``heads[name]``
    ((3,) world space), each keeping its orientation and length (live's exact answer: the joints
    the rig step re-places; Synthesize brings in the whole rig). Bones' rest positions change only
    in edit mode: the armature is made the active object for the time it takes and goes into edit
    mode and back (``mode_set`` works on the view layer's active object, not on a context
    override); the object the artist works on stays in its mode (sculpt mode included), active
    again after, and the selection is left as it was."""
    if not rig.visible_get(view_layer=context.view_layer):
        raise InputError(
            f"live: the result's armature {rig.name!r} is hidden or not in the view layer, so its bones cannot be moved; "
            "show it and turn live on again"
        )
    to_rig = np.linalg.inv(np.array(rig.matrix_world))
    objects = context.view_layer.objects
    before = objects.active
    objects.active = rig
    try:
        bpy.ops.object.mode_set(mode="EDIT")
        try:
            for bone in rig.data.edit_bones:
                if bone.name in heads:
                    matrix = bone.matrix.copy()
                    matrix.translation = to_rig[:3, :3] @ heads[bone.name] + to_rig[:3, 3]
                    bone.matrix = matrix
        finally:
            bpy.ops.object.mode_set(mode="OBJECT")
    finally:
        objects.active = before


def skeleton_arrays(rig: bpy.types.Object) -> SkeletonArrays:
    """An armature's bones as a Skeleton, as Blender's USD exporter names them (``Neck/Head/Jaw``,
    parents first): bind transforms in world space, rest transforms relative to the parent bone."""
    world = np.array(rig.matrix_world)
    order: list = []
    todo = [b for b in rig.data.bones if b.parent is None]
    while todo:  # depth first, children in Blender's order
        bone = todo.pop(0)
        order.append(bone)
        todo[:0] = list(bone.children)
    paths = {b.name: "/".join([p.name for p in reversed(b.parent_recursive)] + [b.name]) for b in order}
    local = {b.name: np.array(b.matrix_local) for b in order}  # armature space, column vectors
    bind = np.stack([(world @ local[b.name]).T for b in order])
    rest = np.stack([(np.linalg.inv(local[b.parent.name]) @ local[b.name] if b.parent else world @ local[b.name]).T for b in order])
    return SkeletonArrays([paths[b.name] for b in order], bind, rest)


def skin_arrays(obj: bpy.types.Object, joints: list[str]) -> tuple[np.ndarray, np.ndarray] | None:
    """(joint indices (n, I), weights (n, I), each point's weights summing to 1) of mesh object ``obj``
    from its vertex groups named as bones (``joints``' last names); None when no group weighs on it."""
    column = {j.rsplit("/", 1)[-1]: k for k, j in enumerate(joints)}
    groups = {g.index: column[g.name] for g in obj.vertex_groups if g.name in column}
    dense = np.zeros((len(obj.data.vertices), len(joints)))
    for v in obj.data.vertices:  # Blender reads vertex-group weights per vertex only
        for g in v.groups:
            if g.group in groups:
                dense[v.index, groups[g.group]] += g.weight
    if not dense.any():
        return None
    total = dense.sum(axis=1, keepdims=True)
    dense = np.divide(dense, total, out=np.zeros_like(dense), where=total > 0)
    influences = max(int((dense > 0).sum(axis=1).max()), 1)
    indices = np.argsort(-dense, axis=1, kind="stable")[:, :influences]
    return indices.astype(np.int32), np.take_along_axis(dense, indices, axis=1)


def write_collection(
    context: bpy.types.Context,
    collection: bpy.types.Collection,
    folder: str,
    meters_per_unit: float,
    leave_out: frozenset[bpy.types.Object] = frozenset(),
) -> list[str]:
    """A training collection as stage files: one per child collection (a character of several
    meshes), or, with none, one per mesh object that has shape keys; the objects in ``leave_out``
    (the result and what is under it) are no character's. The meshes left out otherwise (without
    shape keys; beside child collections) are named in one warning (``LOGGER``)."""
    groups, skipped = collection_characters(collection, leave_out)
    bare = next((name for name, objs in groups if not any(has_keys(o) for o in objs)), None)
    if bare is not None:
        raise InputError(
            f"collection {collection.name!r}: its character {bare!r} has no shape keys, so no expressions to learn from; "
            "give its meshes shape keys, or move it out of the collection"
        )
    if skipped:
        LOGGER.warning(skipped)
    if len(groups) < 2:
        raise InputError(
            f"collection {collection.name!r} holds {len(groups)} character(s); blendsynth needs at least 2 "
            "(child collections of meshes, or mesh objects with shape keys)" + (f"; {skipped}" if skipped else "")
        )
    return [
        write_scene_character(context, objs, os.path.join(folder, f"{stem(name)}.usdc"), stem(name), meters_per_unit, shape_keys=True)
        for name, objs in groups
    ]


def collection_characters(
    collection: bpy.types.Collection, leave_out: frozenset[bpy.types.Object] = frozenset()
) -> tuple[list[tuple[str, list[bpy.types.Object]]], str | None]:
    """([(character, its mesh objects)], the line naming the meshes that are no character's, or None)
    of a training collection (``write_collection``)."""
    meshes = [o for o in collection.objects if o.type == "MESH" and o not in leave_out]
    if collection.children:
        groups = [
            (c.name, sorted((o for o in c.all_objects if o.type == "MESH" and o not in leave_out), key=lambda o: o.name))
            for c in collection.children
        ]
        why = "meshes beside its child collections, and each child collection is one character"
        out = meshes
    else:
        groups = [(o.name, [o]) for o in meshes if has_keys(o)]
        why = "no shape keys, so no expressions to learn from"
        out = [o for o in meshes if not has_keys(o)]
    names = sorted(o.name for o in out)
    skipped = f"collection {collection.name!r} leaves out {', '.join(names)}: {why}" if names else None
    return [(name, objs) for name, objs in groups if objs], skipped


def has_keys(obj: bpy.types.Object) -> bool:
    """Whether mesh object ``obj`` has a shape key besides its reference key (an expression)."""
    keys = obj.data.shape_keys
    return keys is not None and len(keys.key_blocks) > 1


def training_files(folder: str) -> list[str]:
    """The training characters' files in ``folder``, sorted (``training_library``)."""
    return [c.path for c in training_library(folder)]


#: the last training folder read: (its path, its entries' names and signatures) and its characters
_LIBRARY: dict[str, tuple[tuple | None, list[LibraryCharacter]]] = {}


def folder_signature(folder: str) -> tuple | None:
    """The names, modification times and sizes of the files in ``folder`` (``//`` relative to the
    .blend file), sorted; None when it is no folder: what changes when a character is added,
    removed or saved again."""
    path = bpy.path.abspath(folder)
    try:
        return tuple(sorted((e.name, st.st_mtime_ns, st.st_size) for e in os.scandir(path) if e.is_file() for st in [e.stat()]))
    except OSError:
        return None


def training_library(folder: str) -> list[LibraryCharacter]:
    """The training characters of ``folder`` (``stage.library``: every USD file in it but
    blendsynth's own, each a character with expressions, or one line naming the file); read again
    only when a file in the folder has changed since (live, Synthesize after Synthesize)."""
    if folder.startswith("//") and not bpy.data.filepath:
        raise InputError(
            f"training folder {folder!r} is relative to the .blend file, which is not saved yet; save the file or give an absolute path"
        )
    path = bpy.path.abspath(folder)
    if not os.path.isabs(path):
        raise InputError(
            f"training folder {folder!r} is a relative path; give an absolute path, or one relative to the saved .blend file (//)"
        )
    if not os.path.isdir(path):
        raise InputError(f"training folder {folder!r} is not a folder; choose the folder of the library's USD characters")
    seen = folder_signature(folder)
    known = _LIBRARY.get(path)
    if known is not None and known[0] == seen:
        return known[1]
    found = folder_characters(path)
    _LIBRARY.clear()
    _LIBRARY[path] = (seen, found)
    return found


def _key_arrays(obj) -> dict[str, np.ndarray]:
    """{'Basis': (n, 3) points, shape key: (n, 3) points} of a mesh object, object space."""
    mesh = obj.data
    n = len(mesh.vertices)
    keys = mesh.shape_keys
    if not keys:
        return {"Basis": _co(mesh, n)}
    return {"Basis" if k == keys.reference_key else k.name: _co(k, n) for k in keys.key_blocks}


def _same_topology(a, b) -> bool:
    if len(a.vertices) != len(b.vertices) or len(a.polygons) != len(b.polygons) or len(a.loops) != len(b.loops):
        return False
    ia, ib = np.empty(len(a.loops), dtype=np.int32), np.empty(len(b.loops), dtype=np.int32)
    a.loops.foreach_get("vertex_index", ia)
    b.loops.foreach_get("vertex_index", ib)
    return bool(np.array_equal(ia, ib))


def set_key(target: bpy.types.Object, name: str, co: np.ndarray, *, update: bool = True) -> None:
    """Set one shape key of mesh object ``target`` ('Basis': its points and reference key) to
    ``co`` (n, 3) or flat (3n,), object space, in place; a key it lacks is added. ``update``:
    tag the mesh for redraw (live tags it once after its last key)."""
    mesh = target.data
    flat = np.ascontiguousarray(co, dtype=np.float32).ravel()
    if name == "Basis":
        mesh.attributes["position"].data.foreach_set("vector", flat)
        if mesh.shape_keys is not None:
            mesh.shape_keys.reference_key.points.foreach_set("co", flat)
    else:
        if mesh.shape_keys is None:
            target.shape_key_add(name="Basis", from_mix=False)
        block = mesh.shape_keys.key_blocks.get(name) or target.shape_key_add(name=name, from_mix=False)
        block.points.foreach_set("co", flat)
        ours = our_keys(target)
        if name not in ours:
            mark_keys(target, {*ours, name})
    if update:
        mesh.update()


#: the custom property of a result object naming the shape keys blendsynth wrote (one a line):
#: only those are replaced or removed, never a key the artist added (a corrective, say)
KEYS_MARK = "blendsynth_keys"


def our_keys(target: bpy.types.Object) -> set[str]:
    """The names of the shape keys of ``target`` blendsynth wrote (``KEYS_MARK``)."""
    return set(str(target.get(KEYS_MARK, "")).splitlines())


def mark_keys(target: bpy.types.Object, names: Iterable[str]) -> None:
    """Record ``names`` as the shape keys of ``target`` blendsynth wrote."""
    target[KEYS_MARK] = "\n".join(sorted(n for n in names if n != "Basis"))


def keep_keys(target: bpy.types.Object, names: set[str]) -> None:
    """Remove the shape keys blendsynth wrote on ``target`` that are not in ``names``, with their
    drivers (an inbetween's); the reference key and the artist's own keys stay."""
    keys = target.data.shape_keys
    if keys is None:
        return
    ours = our_keys(target)
    gone = [k.name for k in keys.key_blocks if k.name in ours and k.name not in names and k != keys.reference_key]
    for name in gone:
        target.shape_key_remove(keys.key_blocks[name])
    drivers = keys.animation_data.drivers if keys.animation_data else []
    for fcurve in [f for f in drivers if any(f.data_path == f'key_blocks["{name}"].value' for name in gone)]:
        drivers.remove(fcurve)  # an inbetween's driver goes with its key (left, it is invalid: Blender warns at each evaluation)
    mark_keys(target, {k.name for k in keys.key_blocks if k.name in ours or k.name in names} - {keys.reference_key.name})


def set_keys(target: bpy.types.Object, keys: Mapping[str, np.ndarray]) -> None:
    """Give mesh object ``target`` these points ('Basis') and shape keys ({name: (n, 3) points},
    object space), in place: keys it has and ``keys`` lacks are removed, new ones added."""
    for name, co in keys.items():
        set_key(target, name, co, update=False)
    keep_keys(target, set(keys))
    target.data.update()


def update_in_place(target: bpy.types.Object, source: bpy.types.Object) -> None:
    """Give mesh object ``target`` the points, shape keys and attributes of ``source`` (same topology)."""
    set_keys(target, _key_arrays(source))
    drop_unreadable(target.data)
    copy_attributes(target.data, source.data)
    target.data.update()


#: the field of an attribute's elements by its data type (``foreach_get`` reads it)
_FIELD = {
    "FLOAT": "value",
    "INT": "value",
    "BOOLEAN": "value",
    "FLOAT_COLOR": "color",
    "BYTE_COLOR": "color",
    "FLOAT_VECTOR": "vector",
    "FLOAT2": "vector",
}
_WIDTH = {"color": 4, "vector": 3, "value": 1}


def copy_attributes(target: bpy.types.Object, source: bpy.types.Object) -> None:
    """The result's own attributes (the composition's weights, labels, residual, colours, UVs) from
    mesh ``source`` into mesh ``target`` of the same topology; Blender's internal ones are its own."""
    for attr in source.attributes:
        if attr.name.startswith(".") or attr.name == "position" or attr.is_internal or attr.data_type not in _FIELD:
            continue
        field = _FIELD[attr.data_type]
        width = 2 if attr.data_type == "FLOAT2" else _WIDTH[field]
        dtype = np.float32 if attr.data_type not in ("INT", "BOOLEAN") else (np.int32 if attr.data_type == "INT" else bool)
        values = np.empty(len(attr.data) * width, dtype=dtype)
        attr.data.foreach_get(field, values)
        mine = target.attributes.get(attr.name)
        if mine is not None and (mine.data_type != attr.data_type or mine.domain != attr.domain):
            target.attributes.remove(mine)
            mine = None
        if mine is None:
            mine = target.attributes.new(attr.name, attr.data_type, attr.domain)
        mine.data.foreach_set(field, values)


def bring_in_result(context: bpy.types.Context, path: str, previous: bpy.types.Object | None) -> bpy.types.Object:
    """Import the result stage at ``path`` and return the result object: ``previous`` updated in
    place when it is a mesh of the same topology, else the imported mesh (an Empty holding the
    meshes when the character has several). Armatures without bones (Blender's import of a
    Skeleton that only carries blend shapes) are removed. Call it inside ``artists_view`` (the
    importer selects and activates what it brings in; Edit Mode holds its own copy of a mesh).
    When this fails, what it imported is removed again."""
    before = set(bpy.data.objects)
    layers = context.view_layer
    active = layers.active_layer_collection
    layers.active_layer_collection = layers.layer_collection  # into the scene's own collection, never the training one
    try:
        with importer_quiet():  # its "USD import of '<the job's temporary file>' took" line: not the artist's file
            bpy.ops.wm.usd_import(filepath=path, import_skeletons=True, import_blendshapes=True, read_mesh_attributes=True)
    finally:
        layers.active_layer_collection = active
    new = [o for o in bpy.data.objects if o not in before]
    imported = {o.as_pointer() for o in new}
    try:
        return _taken(path, previous, new)
    except BaseException:
        for o in [o for o in bpy.data.objects if o.as_pointer() in imported]:  # those not removed or kept yet
            _delete(o)
        raise


@contextlib.contextmanager
def importer_quiet() -> Iterator[None]:
    """Within: what Blender's C++ prints to standard output (file descriptor 1) dropped, its C buffer
    flushed before the descriptor is back (where the C library cannot be reached, nothing is dropped)."""
    try:
        libc = ctypes.CDLL(None)
    except (OSError, TypeError):  # Windows: no process-wide C library handle
        yield
        return

    def flush() -> None:
        libc.fflush(None)

    with native_output_dropped(1, flush):
        yield


@contextlib.contextmanager
def artists_view(context: bpy.types.Context, changed: Iterable[bpy.types.Object] = ()) -> Iterator[None]:
    """Within: none of the objects ``changed`` (the result's) in Edit Mode (Edit Mode holds its
    own copy of a mesh, written back when it ends: points or shape keys set meanwhile would be
    lost, and the mesh's attributes are not there to set): when one is, every object in Edit Mode
    leaves it together, its edits written to its mesh. After, whatever happened within (Blender's
    importer selects and activates what it brings in): the active object, the selection and the
    objects in Edit Mode as the artist had them. Sculpt Mode and the other modes stay as they
    are (they work on the mesh itself)."""
    layer = context.view_layer
    active = layer.objects.active
    active_name = active.name if active is not None else None
    selected = {o.name for o in layer.objects if o.select_get(view_layer=layer)}
    editing = [o.name for o in layer.objects if o.mode == "EDIT"] if any(o.mode == "EDIT" for o in changed) else []
    if editing:
        layer.objects.active = layer.objects[editing[0]]
        bpy.ops.object.mode_set(mode="OBJECT")  # every object in Edit Mode leaves it together, its edits kept
    try:
        yield
    finally:
        back = [layer.objects[n] for n in editing if n in layer.objects]
        if back:
            for o in layer.objects:
                o.select_set(o in back, view_layer=layer)
            layer.objects.active = back[0]
            bpy.ops.object.mode_set(mode="EDIT")  # the selected objects of the active one's type, as the artist had them
        for o in layer.objects:
            o.select_set(o.name in selected, view_layer=layer)
        layer.objects.active = layer.objects.get(active_name) if active_name is not None else None


def flush_edit_mode(objects: Iterable[bpy.types.Object]) -> None:
    """The Edit Mode edits of mesh ``objects`` written to their meshes, Edit Mode kept (what they
    show is what is read: the sculpt edited in Edit Mode)."""
    for o in objects:
        if o.type == "MESH" and o.mode == "EDIT":
            o.update_from_editmode()


def _taken(path: str, previous: bpy.types.Object | None, new: list) -> bpy.types.Object:
    """The result from the objects ``new`` the importer made (``bring_in_result``)."""
    for o in [o for o in new if o.type == "ARMATURE" and not o.data.bones]:
        for child in o.children:
            child.parent = None
            for m in [m for m in child.modifiers if m.type == "ARMATURE" and m.object == o]:
                child.modifiers.remove(m)
        new.remove(o)
        _delete(o)
    meshes = [o for o in new if o.type == "MESH"]
    if not meshes:
        raise InputError(f"{path}: Blender imported no mesh from the result")
    keep_skin(meshes)
    for o in meshes:
        drop_unreadable(o.data)
        o[PART_MARK] = base_name(o.name)  # the importer names it as its Mesh prim's Xform: the character's mesh
        keys = o.data.shape_keys
        mark_keys(o, [k.name for k in keys.key_blocks if k != keys.reference_key] if keys else [])
    for o in new:
        if o.type == "ARMATURE":
            o[RIG_MARK] = True
    pairs = _pairs(previous, meshes)
    if pairs is not None:
        rigs = [o for o in new if o.type == "ARMATURE"]  # the re-placed joints: they replace the previous rig
        for mine, theirs in pairs:
            update_in_place(mine, theirs)
            _take_rig(mine, theirs)
            _take_skin(mine, theirs)
        for rig in rigs:  # out of the import's holder, which goes: under the previous result's, when it has one
            _adopt(rig, previous if previous is not None and previous.type == "EMPTY" and rig.parent in new else None)
        for o in new:
            if o not in rigs:
                _delete(o)
        return previous
    if len(meshes) == 1:
        result = meshes[0]
        for o in [o for o in new if o is not result and o.type == "EMPTY" and o in {p for p in [result.parent] if p}]:
            world = result.matrix_world.copy()
            result.parent = None
            result.matrix_world = world
            new.remove(o)
            _delete(o)
        return result
    roots = [o for o in new if o.parent is None]
    holders = [o for o in roots if o.type == "EMPTY"]
    if len(roots) > 1 and len(holders) == 1:  # a rigged result's meshes come in beside its SkelRoot's Empty
        for o in roots:
            if o is not holders[0]:
                _adopt(o, holders[0])
        return holders[0]
    return roots[0] if len(roots) == 1 else meshes[0]


def _adopt(obj, parent) -> None:
    """Parent ``obj`` to ``parent`` (None: no parent), where it is in the world staying put."""
    world = obj.matrix_world.copy()
    obj.parent = parent
    obj.matrix_world = world


#: the custom property that marks a material blendsynth made (the composed skin): the next
#: Synthesize replaces it, never a material the artist assigned
SKIN_MARK = "blendsynth_skin"


def keep_skin(meshes: Sequence[bpy.types.Object]) -> None:
    """The composed skin of imported ``meshes`` kept: Blender's importer wires the result's
    UsdPreviewSurface (the diffuse, roughness and normal maps blendsynth composed) into a
    Principled BSDF with image textures; each material is marked as blendsynth's and its images
    packed into the .blend file (the job's folder is temporary; a packed image saves with the file),
    its path ``packed_path``'s (Unpack writes it beside the .blend file)."""
    for material in {m for o in meshes for m in o.data.materials if m is not None}:
        material[SKIN_MARK] = True
        for node in material.node_tree.nodes if material.node_tree else ():
            if node.type == "TEX_IMAGE" and node.image is not None and node.image.packed_file is None:
                node.image.pack()
                node.image.filepath_raw = packed_path(node.image.filepath_raw)


def packed_path(path: str) -> str:
    """Where a packed skin image says it is: ``//textures/<its file's name>``, beside the .blend
    file, where Image > Unpack writes it (the job's folder it was read from is gone)."""
    return "//textures/" + os.path.basename(bpy.path.abspath(path))


def _take_skin(mine, theirs) -> None:
    """``theirs``'s composed skin onto ``mine``, slot by slot, where ``mine`` has no material or
    blendsynth's: the previous skin (and its images) removed, the new one under its name."""
    slots = mine.data.materials
    for i, skin in enumerate(theirs.data.materials):
        if i >= len(slots):
            slots.append(skin)
            continue
        old = slots[i]
        if old is not None and not old.get(SKIN_MARK):
            continue  # the artist's material stays
        slots[i] = skin
        if old is not None and skin is not None and old.users == 0:
            name, images = old.name, [n.image for n in old.node_tree.nodes if n.type == "TEX_IMAGE" and n.image] if old.node_tree else []
            bpy.data.materials.remove(old)
            skin.name = name
            for image in images:
                if image.users == 0:
                    bpy.data.images.remove(image)
            for node in skin.node_tree.nodes if skin.node_tree else ():
                if node.type == "TEX_IMAGE" and node.image is not None:
                    node.image.name = base_name(node.image.name)


#: the custom property that marks an armature object blendsynth made (the re-placed joints): the
#: next Synthesize replaces it, never an armature the artist made or rigged the result with
RIG_MARK = "blendsynth_rig"


def _ours(armature) -> bool:
    return armature is not None and bool(armature.get(RIG_MARK))


def our_armature(objects: Iterable[bpy.types.Object]) -> bpy.types.Object | None:
    """The armature blendsynth made that deforms the meshes ``objects``, or None (the artist's never)."""
    return next((m.object for o in objects for m in o.modifiers if m.type == "ARMATURE" and _ours(m.object)), None)


def _take_rig(mine, theirs) -> None:
    """``mine`` skinned as ``theirs`` (same topology) is: its Armature modifiers on blendsynth's
    previous armature (or on none) moved to ``theirs``'s armature (one added when it has none), its
    parent too when that was blendsynth's, the vertex groups of the joints (and of blendsynth's
    previous bones) replaced by ``theirs``'s weights; the previous armature removed when it is
    blendsynth's and nothing else uses it. The artist's armatures, modifiers and groups stay."""
    rig = next((m.object for m in theirs.modifiers if m.type == "ARMATURE" and m.object), None)
    if rig is None:
        return
    old = {m.object for m in mine.modifiers if m.type == "ARMATURE" and _ours(m.object)}
    ours = [m for m in mine.modifiers if m.type == "ARMATURE" and (m.object is None or _ours(m.object))]
    for m in ours or [mine.modifiers.new("blendsynth", "ARMATURE")]:
        m.object = rig
    if theirs.parent is rig and (mine.parent is None or _ours(mine.parent)):
        _adopt(mine, rig)
    _take_groups(mine, theirs, {b.name for a in old for b in a.data.bones})
    for armature in old - {rig}:
        if not [o for o in bpy.data.objects if o is not mine and any(m.type == "ARMATURE" and m.object == armature for m in o.modifiers)]:
            name = armature.name
            _delete(armature)
            rig.name = name  # the rig keeps its name across re-synthesizes


def _take_groups(mine, theirs, previous: set[str]) -> None:
    """``theirs``'s vertex groups (its joints' weights) onto ``mine``: the groups named as them or
    as blendsynth's ``previous`` bones replaced, the artist's other groups kept."""
    for group in [g for g in mine.vertex_groups if g.name in previous or g.name in theirs.vertex_groups]:
        mine.vertex_groups.remove(group)
    for group in theirs.vertex_groups:
        weights = group_weights(theirs, group.name)
        target = mine.vertex_groups.new(name=group.name)
        for w in np.unique(weights[weights > 0]):
            target.add(np.flatnonzero(weights == w).tolist(), float(w), "REPLACE")


def _pairs(previous, meshes) -> list | None:
    """(previous mesh, imported mesh) for every imported mesh, when the previous result has a mesh
    of the same name (one mesh each: those two) and topology for each; else None."""
    if previous is None:
        return None
    mine = [o for o in [previous, *previous.children_recursive] if o.type == "MESH"]
    if len(mine) == len(meshes) == 1:
        pairs = [(mine[0], meshes[0])]
    else:
        by_name = {part_of(o): o for o in mine}
        pairs = [(by_name.get(part_of(m)), m) for m in meshes]
    if len(mine) != len(meshes) or any(a is None or not _same_topology(a.data, b.data) for a, b in pairs):
        return None
    return pairs


#: how an inbetween's shape key is named: the expression's key, a slash, the inbetween's name
INBETWEEN_KEY = "{expression}/{inbetween}"


def add_inbetweens(obj: bpy.types.Object, inbetweens: Sequence[InbetweenArrays]) -> None:
    """The inbetweens of a mesh's expressions as shape keys driven by their expression's key.

    Blender adds keys; UsdSkel interpolates an expression piecewise-linearly through its
    inbetweens (weight w_i: the inbetween's shape). So the key ``EXPR/NAME`` holds the inbetween's
    difference from the straight line, ``ib_i - w_i * full``, and a driver sets its value to a hat
    of the expression key's value ``v``: 1 at ``w_i``, 0 at the neighbouring weights (0, 1 and the
    other inbetweens). ``v * full + sum(hat_i(v) * (ib_i - w_i * full))`` is then UsdSkel's shape
    at every ``v`` between the outer weights; the expression's slider is the one to move."""
    mesh = obj.data
    keys = mesh.shape_keys
    if keys is None or not inbetweens:
        return
    basis = _co(keys.reference_key, len(mesh.vertices))
    inv = np.linalg.inv(np.array(obj.matrix_world))[:3, :3]
    for expression, ibs in inbetweens_by_expression(inbetweens).items():
        full_key = keys.key_blocks.get(expression)
        if full_key is None:
            continue
        full = _co(full_key, len(mesh.vertices)) - basis
        knots = inbetween_knots(ibs)
        for ib in ibs:
            name = INBETWEEN_KEY.format(expression=expression, inbetween=ib.name)
            set_key(obj, name, basis + ib.offsets @ inv.T - ib.weight * full, update=False)
            drive_inbetween(obj, expression, name, ib.weight, knots)
    mesh.update()


def inbetweens_by_expression(inbetweens: Sequence[InbetweenArrays]) -> Mapping[str, list[InbetweenArrays]]:
    """The inbetweens (``stage.arrays.InbetweenArrays``) grouped by their expression, in order."""
    by_expression: dict[str, list] = {}
    for ib in inbetweens:
        by_expression.setdefault(ib.expression, []).append(ib)
    return by_expression


def inbetween_knots(inbetweens: Sequence[InbetweenArrays]) -> list[float]:
    """The weights an expression's inbetween ramps turn at: 0, each inbetween's, 1."""
    return sorted({0.0, 1.0, *(ib.weight for ib in inbetweens)})


def drive_inbetween(obj: bpy.types.Object, expression: str, name: str, weight: float, knots: list[float]) -> None:
    """The driver of inbetween key ``name`` of ``expression`` (``add_inbetweens``): a hat of the
    expression key's value over ``knots``; kept when it is already that hat."""
    keys = obj.data.shape_keys
    block = keys.key_blocks[name]
    block.slider_min, block.slider_max = 0.0, 1.0
    k = knots.index(weight)
    lo, hi = knots[max(k - 1, 0)], knots[min(k + 1, len(knots) - 1)]
    up = f"(v - {lo!r}) / {weight - lo!r}" if weight > lo else "1.0"
    down = f"({hi!r} - v) / {hi - weight!r}" if hi > weight else "1.0"
    expression_text = f"max(0.0, min({up}, {down}))"
    path = f'key_blocks["{name}"].value'
    have = keys.animation_data.drivers.find(path) if keys.animation_data else None
    if have is not None and have.driver.expression == expression_text and have.driver.is_valid:
        return  # the same ramp as before (live: every answer): keep it
    block.driver_remove("value")
    driver = block.driver_add("value").driver
    driver.type = "SCRIPTED"
    var = driver.variables.new()
    var.name, var.type = "v", "SINGLE_PROP"
    var.targets[0].id_type = "KEY"
    var.targets[0].id = keys
    var.targets[0].data_path = f'key_blocks["{expression}"].value'
    driver.expression = expression_text


#: the colour attributes the composition view shows (the result's own displayColor: the weights
#: mixed over the palette; the residual's heat ramp, made from ``blendsynth:residual`` when shown)
CHARACTER_COLOURS = "displayColor"
RESIDUAL_COLOURS = "blendsynth:residualColor"


def result_meshes(result: bpy.types.Object | None) -> list[bpy.types.Object]:
    """The mesh objects of a result (the object, or the meshes under it)."""
    if result is None:
        raise InputError("no result yet: Synthesize (or turn live on) first")
    meshes = [o for o in [result, *result.children_recursive] if o.type == "MESH"]
    if not meshes:
        raise InputError(f"the result {result.name!r} has no mesh")
    return meshes


def character_colours(weights: np.ndarray) -> np.ndarray:
    """(n, 4) float32 RGBA of the composition's weights (n, K) mixed over the palette (no ``bpy``:
    live makes them on its worker)."""
    from ...palette import blended_colours

    rgba = np.ones((len(weights), 4), dtype=np.float32)
    rgba[:, :3] = blended_colours(np.asarray(weights, dtype=np.float64))
    return rgba


def set_character_colours(mesh: bpy.types.Object, rgba: np.ndarray) -> None:
    """displayColor (per point) set to ``rgba`` (n, 4) (``character_colours``)."""
    attr = mesh.color_attributes.get(CHARACTER_COLOURS)
    if attr is not None and (attr.domain != "POINT" or attr.data_type != "FLOAT_COLOR"):
        mesh.color_attributes.remove(attr)
        attr = None
    attr = attr or mesh.color_attributes.new(CHARACTER_COLOURS, "FLOAT_COLOR", "POINT")
    attr.data.foreach_set("color", np.ascontiguousarray(rgba, dtype=np.float32).ravel())


def drop_unreadable(mesh: bpy.types.Mesh) -> None:
    """Remove ``blendsynth:weights`` from a result's mesh: Blender's importer cannot read a primvar
    of K values a point (it keeps one float a point: the first character's, or zeros), so what it
    holds is no weight; each character's weight is ``blendsynth:weight:<character>``."""
    attr = mesh.attributes.get(tokens.WEIGHTS_PRIMVAR)
    if attr is not None:
        mesh.attributes.remove(attr)


def set_composition(
    mesh: bpy.types.Mesh, weights: np.ndarray, labels: np.ndarray, residual: np.ndarray, identifiers: Sequence[str]
) -> None:
    """The composition's attributes of mesh ``mesh`` (per point) as Synthesize's import has them
    (live: with each answer): ``blendsynth:weight:<character>`` from ``weights`` (n, K) for each
    character's identifier (those of characters no longer in it removed), ``blendsynth:label``
    (n,) and ``blendsynth:residual`` (n,); the Residual view's colours again when it is the one
    shown (``blendsynth:weights``, which Blender cannot hold, is no attribute: ``drop_unreadable``)."""
    current = {tokens.WEIGHT_PRIMVAR_PREFIX + i for i in identifiers}
    for name in [a.name for a in mesh.attributes if a.name.startswith(tokens.WEIGHT_PRIMVAR_PREFIX) and a.name not in current]:
        mesh.attributes.remove(mesh.attributes[name])
    columns = np.asarray(weights, dtype=np.float32)
    for j, ident in enumerate(identifiers):
        _point_values(mesh, tokens.WEIGHT_PRIMVAR_PREFIX + ident, "FLOAT", columns[:, j])
    _point_values(mesh, tokens.LABEL_PRIMVAR, "INT", np.asarray(labels, dtype=np.int32))
    _point_values(mesh, tokens.RESIDUAL_PRIMVAR, "FLOAT", np.asarray(residual, dtype=np.float32))
    shown = mesh.color_attributes.active_color
    if shown is not None and shown.name == RESIDUAL_COLOURS:
        show_colours(mesh, "RESIDUAL")


def _point_values(mesh: bpy.types.Mesh, name: str, data_type: str, values: np.ndarray) -> None:
    """Attribute ``name`` of ``mesh``, per point, of ``data_type`` ('FLOAT', 'INT'), set to ``values`` (n,)."""
    attr = mesh.attributes.get(name)
    if attr is not None and (attr.data_type != data_type or attr.domain != "POINT"):
        mesh.attributes.remove(attr)
        attr = None
    attr = attr or mesh.attributes.new(name, data_type, "POINT")
    attr.data.foreach_set("value", np.ascontiguousarray(values).ravel())


def show_colours(mesh: bpy.types.Object, mode: str) -> None:
    """Make the composition's colours (``CHARACTERS``) or the residual's (``RESIDUAL``) the mesh's
    active colour attribute, which the viewport's Solid shading shows in Attribute colour."""
    if mode == "RESIDUAL":
        from ...palette import heat

        res = mesh.attributes.get("blendsynth:residual")
        if res is None:
            raise InputError(f"the result {mesh.name!r} has no blendsynth:residual attribute; Synthesize it again")
        values = np.empty(len(res.data), dtype=np.float32)
        res.data.foreach_get("value", values)
        rgba = np.ones((len(values), 4), dtype=np.float32)
        rgba[:, :3] = heat(values)
        attr = mesh.color_attributes.get(RESIDUAL_COLOURS) or mesh.color_attributes.new(RESIDUAL_COLOURS, "FLOAT_COLOR", res.domain)
        attr.data.foreach_set("color", rgba.ravel())
        name = RESIDUAL_COLOURS
    else:
        name = CHARACTER_COLOURS
    attr = mesh.color_attributes.get(name)
    if attr is None:
        raise InputError(f"the result {mesh.name!r} has no {name} attribute; Synthesize it again")
    mesh.color_attributes.active_color = attr
    mesh.update()


def _delete(obj) -> None:
    """Remove an object this module imported, and its mesh or armature when nothing else uses it."""
    data = obj.data
    kind = {"MESH": bpy.data.meshes, "ARMATURE": bpy.data.armatures}.get(obj.type)
    bpy.data.objects.remove(obj, do_unlink=True)
    if kind is not None and data is not None and data.users == 0:
        kind.remove(data)
