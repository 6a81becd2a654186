"""Colours used wherever blendsynth shows which character is where (USD displayColor, images)."""

from __future__ import annotations

import numpy as np

#: A fixed, readable categorical palette (Tableau 10 plus two), linear-ish sRGB in 0..1.
#: Character k gets colour k modulo its length, in every output, so a TD learns it once.
CHARACTER_COLOURS = np.array(
    [
        [0.122, 0.467, 0.706],  # blue
        [1.000, 0.498, 0.055],  # orange
        [0.173, 0.627, 0.173],  # green
        [0.839, 0.153, 0.157],  # red
        [0.580, 0.404, 0.741],  # purple
        [0.549, 0.337, 0.294],  # brown
        [0.890, 0.467, 0.761],  # pink
        [0.498, 0.498, 0.498],  # grey
        [0.737, 0.741, 0.133],  # olive
        [0.090, 0.745, 0.812],  # cyan
        [0.682, 0.780, 0.910],  # light blue
        [1.000, 0.733, 0.471],  # light orange
    ]
)


def character_colour(k: int | np.ndarray) -> np.ndarray:
    """RGB of character index ``k`` (scalar or array)."""
    return CHARACTER_COLOURS[np.asarray(k) % len(CHARACTER_COLOURS)]


def blended_colours(weights: np.ndarray) -> np.ndarray:
    """(n, 3) each vertex's palette colours mixed by its weights: pure regions show
    their character's colour, transitions show as a blend."""
    k = weights.shape[1]
    return weights @ character_colour(np.arange(k))


def heat(values: np.ndarray, vmax: float | None = None) -> np.ndarray:
    """(n, 3) a perceptually ordered dark-blue -> yellow ramp for values in [0, vmax]."""
    v = np.asarray(values, dtype=np.float64)
    top = float(vmax if vmax is not None else (v.max() if v.size else 1.0)) or 1.0
    t = np.clip(v / top, 0.0, 1.0)
    upper = t >= 0.5  # which half of the ramp: its start and its rise (the same bits as picking both ends)
    f = t * 2
    f[upper] -= 1
    seg = upper.view(np.uint8)
    return _HEAT_STOPS.take(seg, axis=0) + _HEAT_RISE.take(seg, axis=0) * f[:, None]


_HEAT_STOPS = np.array([[0.05, 0.03, 0.30], [0.13, 0.57, 0.55], [0.99, 0.91, 0.14]])
_HEAT_RISE = _HEAT_STOPS[1:] - _HEAT_STOPS[:-1]
