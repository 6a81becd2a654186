"""Rigid pre-alignment (rotation + translation, no scale) of a character to the target."""

from __future__ import annotations

import numpy as np


def rigid_fit(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kabsch: the proper rotation R and translation t minimising ||source R^T + t - target||.

    source, target : (n, 3)
    returns R (3, 3) with det +1, t (3,)
    """
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    h = (source - mu_s).T @ (target - mu_t)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, mu_t - mu_s @ r.T


def apply_rigid(points: np.ndarray, rotation: np.ndarray, translation: np.ndarray | None = None) -> np.ndarray:
    """points R^T + t (pass no translation for offsets, which only rotate)."""
    out = points @ rotation.T
    return out if translation is None else out + translation
