"""Joints and skin weights of the new character, from the training skeletons and the composition.

numpy only. Matrices follow USD's row-vector convention (``p' = p @ M``, the
translation in the last row); ``bind`` holds each joint's transform in the
character root's space, ``rest`` each joint's transform relative to its parent.

Joint placement: a joint moves with the surface it drives. Its *anchors* are
the vertices it influences (mean skin weight over the characters above
``ANCHOR_MIN_WEIGHT``, weighted by it), or, for a joint that influences none,
the ``NEAREST_ANCHORS`` vertices nearest to it. Character k's joint, carried
by the weighted mean displacement of the anchors from that character to the
new neutral, is one estimate; the estimates are blended with the
composition's weights averaged over the anchors (omega_k). A sculpt equal to
a training character reproduces its skeleton exactly, and a translated one
translates it. (Measured on the procedural faces, bench/quality.py: fitting a
local affine or scale map per character instead amplified the anchors' noise
through the joint's lever arm, 1.3-5x worse: decision record 008.)

Orientations are kept from the training skeletons: the omega-weighted average
of the characters' joint rotations (quaternions, sign-aligned, normalised), so
a joint that every character orients alike keeps that orientation exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: A vertex anchors a joint when the joint's mean skin weight there is at least this.
ANCHOR_MIN_WEIGHT = 0.1
#: Joints that skin no vertex (roots, end joints) are anchored by this many nearest vertices.
NEAREST_ANCHORS = 32


@dataclass
class PlacedSkeleton:
    """The new character's joints: (J, 4, 4) bind (root space) and rest (parent space) transforms."""

    bind: np.ndarray
    rest: np.ndarray
    omega: np.ndarray  # (J, K) how much each character's joint counted
    moved: np.ndarray  # (J, K) distance of each new joint from each character's


def local_from_bind(bind: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J, 4, 4) rest transforms (relative to the parent) from root-space binds; roots keep theirs."""
    rest = bind.copy()
    for j, p in enumerate(parents):
        if p >= 0:
            rest[j] = bind[j] @ np.linalg.inv(bind[p])
    return rest


def _quaternions(r: np.ndarray) -> np.ndarray:
    """(m, 4) unit quaternions (w, x, y, z) of (m, 3, 3) rotation matrices (row-vector convention)."""
    m = np.transpose(r, (0, 2, 1))  # column-vector matrices
    w = np.sqrt(np.maximum(0.0, 1 + m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2])) / 2
    x = np.sqrt(np.maximum(0.0, 1 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2])) / 2
    y = np.sqrt(np.maximum(0.0, 1 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2])) / 2
    z = np.sqrt(np.maximum(0.0, 1 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2])) / 2
    x = np.copysign(x, m[:, 2, 1] - m[:, 1, 2])
    y = np.copysign(y, m[:, 0, 2] - m[:, 2, 0])
    z = np.copysign(z, m[:, 1, 0] - m[:, 0, 1])
    q = np.stack([w, x, y, z], axis=1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _rotation(q: np.ndarray) -> np.ndarray:
    """(3, 3) row-vector rotation of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    m = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    return m.T


def _mean_rotation(rots: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """omega-weighted mean of (K, 3, 3) rotations (exact when they all agree)."""
    used = omega > 0
    if np.allclose(rots[used], rots[used][0], atol=1e-12):
        return rots[used][0].copy()
    q = _quaternions(rots)
    ref = q[np.argmax(omega)]
    q = q * np.where(q @ ref < 0, -1.0, 1.0)[:, None]
    mean = (omega[:, None] * q).sum(axis=0)
    return _rotation(mean / np.linalg.norm(mean))


def anchors(neutrals: np.ndarray, bind: np.ndarray, skin: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each joint, (vertex indices, weights) of the surface it is placed against.

    neutrals : (K, n, 3); bind : (K, J, 4, 4); skin : (K, n, J) dense skin weights
    """
    mean_skin = skin.mean(axis=0)
    out = []
    for j in range(bind.shape[1]):
        idx = np.flatnonzero(mean_skin[:, j] >= ANCHOR_MIN_WEIGHT)
        if idx.size >= 4:
            out.append((idx, mean_skin[idx, j]))
            continue
        d = np.linalg.norm(neutrals - bind[:, j, 3, :3][:, None, :], axis=2).mean(axis=0)
        near = np.argsort(d, kind="stable")[: min(NEAREST_ANCHORS, len(d))]
        out.append((near, np.ones(near.size)))
    return out


def place_joints(
    neutrals: np.ndarray, bind: np.ndarray, parents: np.ndarray, skin: np.ndarray, weights: np.ndarray, new_points: np.ndarray
) -> PlacedSkeleton:
    """The new skeleton (see the module docstring).

    neutrals : (K, n, 3) training neutrals; bind : (K, J, 4, 4) their joints in root space
    skin : (K, n, J) dense skin weights; weights : (n, K) composition; new_points : (n, 3)

    p_j = sum_k omega_jk (p_jk + sum_a beta_a (x_a_new - x_a_k)): every character's
    joint carried by the (anchor-weighted) mean displacement of the surface it
    drives from that character to the new neutral, blended by omega.
    """
    k, j_count = bind.shape[:2]
    out = np.repeat(np.eye(4)[None], j_count, axis=0)
    omega = np.zeros((j_count, k))
    moved = np.zeros((j_count, k))
    for j, (idx, w) in enumerate(anchors(neutrals, bind, skin)):
        w = w / w.sum()
        om = np.clip(w @ weights[idx], 0, None)
        om = om / om.sum() if om.sum() > 0 else np.full(k, 1.0 / k)
        shift = np.einsum("a,kac->kc", w, new_points[idx][None] - neutrals[:, idx])  # (K, 3)
        pos = om @ (bind[:, j, 3, :3] + shift)
        out[j, :3, :3] = _mean_rotation(bind[:, j, :3, :3], om)
        out[j, 3, :3] = pos
        omega[j] = om
        moved[j] = np.linalg.norm(bind[:, j, 3, :3] - pos, axis=1)
    return PlacedSkeleton(out, local_from_bind(out, parents), omega, moved)


def dense_skin(indices: np.ndarray, weights: np.ndarray, n_joints: int) -> np.ndarray:
    """(n, J) dense weights from (n, I) joint indices and weights."""
    n = indices.shape[0]
    out = np.zeros((n, n_joints))
    np.add.at(out, (np.repeat(np.arange(n), indices.shape[1]), indices.ravel()), weights.ravel())
    return out


def blend_skin(skins: np.ndarray, weights: np.ndarray, influences: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, I) joint indices and weights: the characters' skins blended by the composition,
    capped at ``influences`` per vertex (largest kept) and renormalised.

    skins : (K, n, J) dense; weights : (n, K)
    """
    blended = np.einsum("nk,knj->nj", weights, skins)
    order = np.argsort(-blended, axis=1, kind="stable")[:, :influences]
    w = np.take_along_axis(blended, order, axis=1)
    total = w.sum(axis=1, keepdims=True)
    w = np.where(total > 0, w / np.where(total > 0, total, 1.0), 0.0)
    w[total[:, 0] <= 0, 0] = 1.0  # a vertex no joint weights stays on the first (the root)
    order[total[:, 0] <= 0] = 0
    return order.astype(np.int32), w
