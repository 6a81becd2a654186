"""The new character's rig: joints placed on the synthesized neutral, skin weights from the training rigs.

Plain arrays in, plain arrays out (the skins come from ``stage.read.SkinSource``,
which holds no USD objects). See ``geometry.skeleton`` for the placement rule.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geometry.skeleton import blend_skin, dense_skin, place_joints
from ..stage.skin import SkinSource


@dataclass(kw_only=True)
class Rig:
    """joints, parents, bind/rest (J, 4, 4), skin indices/weights (n, I), how it was made."""

    joints: list[str]
    parents: np.ndarray
    bind: np.ndarray
    rest: np.ndarray
    indices: np.ndarray
    weights: np.ndarray
    method: str
    skinned: list[bool]  # per mesh, as the first training character
    skin_rule: str  # "shared" (every character skins alike) or "blended"
    omega: np.ndarray  # (J, K) each character's share of each joint
    moved: np.ndarray  # (J, K) distance of each new joint from each character's

    def report(self, characters: Sequence[str]) -> RigReport:
        """Per joint: where it is and how far it moved from each training character's."""
        return RigReport(
            skin=self.skin_rule,
            influences=int(self.indices.shape[1]),
            joints={  # in the Skeleton's order
                j: JointReport(
                    position=[float(x) for x in self.bind[i, 3, :3]],
                    shares={c: round(float(self.omega[i, k]), 4) for k, c in enumerate(characters) if self.omega[i, k] > 0},
                    moved={c: float(self.moved[i, k]) for k, c in enumerate(characters)},
                )
                for i, j in enumerate(self.joints)
            },
        )


@dataclass(frozen=True)
class JointReport:
    """One joint of the new rig: its bind position, each character's share of it (over 0; "from" in
    the JSON) and how far it moved from each character's joint."""

    position: list[float]
    shares: Mapping[str, float]
    moved: Mapping[str, float]


@dataclass(frozen=True)
class RigReport:
    """The rig in a job's report: how it skins, how many influences a point has, every joint (in order)."""

    skin: str  # "shared" or "blended"
    influences: int
    joints: Mapping[str, JointReport]

    def to_json(self) -> dict[str, Any]:
        return {
            "skin": self.skin,
            "influences": self.influences,
            "joints": {j: {"position": r.position, "from": dict(r.shares), "moved": dict(r.moved)} for j, r in self.joints.items()},
        }


def synthesize_rig(skins: Sequence[SkinSource], neutrals: np.ndarray, weights: np.ndarray, neutral: np.ndarray) -> Rig:
    """The rig of the new character from the training characters' skins (``SkinSource`` each)."""
    first = skins[0]
    n_joints = len(first.joints)
    dense = np.stack([dense_skin(s.indices, s.weights, n_joints) for s in skins])
    placed = place_joints(neutrals, np.stack([s.bind for s in skins]), first.parents, dense, weights, neutral)
    influences = max(s.influences for s in skins)
    shared = all(
        s.indices.shape == first.indices.shape and np.array_equal(s.indices, first.indices) and np.array_equal(s.weights, first.weights)
        for s in skins
    )
    if shared:
        idx, w, rule = first.indices.astype(np.int32), first.weights, "shared"
    else:
        idx, w = blend_skin(dense, weights, influences)
        rule = "blended"
    return Rig(
        joints=list(first.joints),
        parents=first.parents,
        bind=placed.bind,
        rest=placed.rest,
        indices=idx,
        weights=w,
        method=first.method,
        skinned=list(first.skinned),
        skin_rule=rule,
        omega=placed.omega,
        moved=placed.moved,
    )
