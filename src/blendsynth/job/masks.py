"""What the masks give the composition: the region mask's allowances and the lock of a previous result.

Both are sampled at this job's UVs (``vertex_uv``: the target's, else the first training character's).
"""

from __future__ import annotations

import numpy as np

from ..compose import Lock
from ..errors import StageError
from ..options import JobOptions
from ..stage.load import Inputs


def vertex_uv(inputs: Inputs) -> np.ndarray:
    """(N, 2) a UV per vertex of the concatenated meshes (the target's UVs, else the
    first training character's; NaN where a mesh has none)."""
    from ..stage.pictures import uv_layout

    rows = []
    for i, ms in enumerate(inputs.target.meshes):
        uv = None
        for src in (inputs.target, inputs.training[0]):
            m = src.meshes[i]
            try:
                uv = uv_layout(src.stage.GetPrimAtPath(m.prim_path), m.topology, src.where(m.prim_path)).vertex_uv(m.topology.n_points)
                break
            except StageError:
                continue
        rows.append(uv if uv is not None else np.full((ms.topology.n_points, 2), np.nan))
    return np.concatenate(rows)


def region_allowances(inputs: Inputs, job: JobOptions) -> np.ndarray | None:
    """(n, K) the region mask's allowance of every character at every vertex, or None."""
    if not job.region_mask:
        return None
    from ..images.maps import allowances_from_mask  # (OpenImageIO loads only for a mask)

    return allowances_from_mask(job.region_mask, list(inputs.characters.names), vertex_uv(inputs), job.region_character)


def read_lock(inputs: Inputs, job: JobOptions) -> Lock | None:
    """The ``compose.Lock`` of ``--lock PREVIOUS --lock-mask IMAGE``, or None.

    The previous result's weights and labels are read back from its stage, mesh
    by mesh in this job's mesh order; the mask is sampled at this job's UVs.
    """
    if not job.lock or not job.lock_mask:  # (JobOptions takes both or neither)
        return None
    from ..errors import unreadable_file
    from ..images.maps import locked_from_mask
    from ..stage.pictures import ResultView

    problem = unreadable_file(job.lock, "a USD file", "--lock")
    if problem:
        raise StageError(problem)
    view = ResultView(job.lock)
    by_rel = {m[0].rel_path: i for i, m in enumerate(view.meshes)}
    single = len(view.meshes) == 1 and len(inputs.mesh_paths) == 1
    weights: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    tables: list[tuple[tuple[str, ...], np.ndarray]] = []  # each mesh's characters and label table (one result: all alike)
    for i, rel in enumerate(inputs.mesh_paths):
        at = 0 if single else by_rel.get(rel)
        if at is None:
            raise StageError(f"{job.lock}: the locked result has no Mesh {rel!r}; lock a result of this sculpt's layout")
        ms, _, mesh_chars, w, _ = view.meshes[at]
        n = inputs.mesh_slice(i).stop - inputs.mesh_slice(i).start
        if ms.topology.n_points != n:
            raise StageError(
                f"{view.src.where(ms.prim_path)}: the locked result's mesh has {ms.topology.n_points} points; this job's {rel!r} has {n}"
            )
        lab, subsets = view.labels(at)
        tables.append((tuple(mesh_chars), subsets))
        weights.append(w)
        labels.append(lab)
    mask = locked_from_mask(job.lock_mask, vertex_uv(inputs))
    chars, subsets = tables[-1]
    return Lock(
        mask=mask, weights=np.concatenate(weights), labels=np.concatenate(labels), where=job.lock, characters=chars, subsets=subsets
    )
