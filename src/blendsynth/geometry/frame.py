"""Where the sculpt's surface lies among the characters': the composition's position term.

Edge vectors (the paper's descriptor) see a rough sculpt's smooth deviations
as shape: a bump of amplitude a and wavelength w tilts its edges by about
``2 pi a / w``, which at a few percent of the model's size is more than the
training characters' edges differ from each other. Where the characters
share one frame (as a library's heads do) *where* the sculpt's surface lies
tells them apart better: a deviation moves it by ``a`` only, against the
characters' own position spread. The composition (``compose.Composer``)
therefore adds to each sample's edge misfit (in the edge term's unit)

    2 M_s |sum_k w_k xbar_k(s) - (sbar(s) - t)|^2,   M_s = sum_i r_si 2 mu_i,   mu_i = a_i (2 pi / lambda)^2,

on the region's means ``xbar_k``, ``sbar`` weighted by ``r_si 2 mu_i`` (r: the
sample's region operator; what varies inside a region is the detail the edges
read): the same screening the neutral uses (``integrate.sculpt_screen``; the
2 because every edge is read from both its ends), so the fit reads the
sculpt's shape above the wavelength lambda from its positions and below it
from its edges, on any resolution and at any scale (decision 014). ``t`` is
the translation that puts the sculpt in the characters' frame
(``frame_shift``): the one quantity the term needs that the paper's
translation-invariant descriptor did not. ``frame_shift`` models the sculpt
as lying between two characters at every vertex; the composition then
refines t jointly with its own per-sample fits (``refined_frame`` below),
which also hold sculpts blended from more of them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp

#: A refinement stops when its segments repeat (a fixed point), when a round moves t by at
#: most ``SEGMENT_TOLERANCE`` x the characters' size, or after ``SEGMENT_ROUNDS`` rounds.
SEGMENT_ROUNDS = 30
SEGMENT_TOLERANCE = 1e-5

#: Vertices ``frame_shift`` reads at most: every n-th vertex of a larger mesh, and of at
#: most ``FRAME_START_SAMPLE`` when ranking where to start (t is one 3-vector of smooth
#: residuals: 300 vertices give it within 0.1% of the diagonal of 4,000's on the
#: benchmark's sculpts, in a few ms instead of 200; the composition refines it after,
#: ``refined_frame``); the best ``FRAME_STARTS`` starts are refined.
FRAME_SAMPLE = 300
FRAME_START_SAMPLE = 150
FRAME_STARTS = 1

#: With more characters than this, the segments are those between the ones that fit the
#: sculpt best (each moved onto it): 20 characters have 190 segments, 8 have 28.
FRAME_CHARACTERS = 8


class _Segments:
    """The model points of one stride of vertices: every segment between two characters."""

    def __init__(self, x: np.ndarray):
        self.a, self.b = np.triu_indices(x.shape[0], 1)
        self.x = x
        self.d = x[self.a] - x[self.b]  # (P, m, 3)
        self.dd = np.maximum(np.einsum("pmc,pmc->pm", self.d, self.d), np.finfo(float).tiny)
        self.xd = np.einsum("pmc,pmc->pm", x[self.b], self.d)
        self.rows = np.arange(x.shape[1])

    def _distances(self, yd: np.ndarray, yy: np.ndarray):
        """Where on each segment (clipped to it) and the squared distance, from ``(y - x_b) . d`` and ``|y - x_b|^2``."""
        lam = np.clip(yd / self.dd, 0.0, 1.0)
        return lam, yy - lam * (2.0 * yd - lam * self.dd)

    def nearest(self, s: np.ndarray, t: np.ndarray):
        """Each vertex of ``s - t``: its nearest segment, where on it (in [0, 1]) and the residual."""
        y = s - t
        yk = y[None] - self.x  # (K, m, 3)
        yy = np.einsum("kmc,kmc->km", yk, yk)[self.b]
        yd = np.einsum("mc,pmc->pm", y, self.d) - self.xd
        lam, dist = self._distances(yd, yy)
        best = dist.argmin(axis=0)
        lb = lam[best, self.rows]
        return best, lb, yk[self.b[best], self.rows] - lb[:, None] * self.d[best, self.rows]

    def scores(self, s: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """(S,) the mean squared distance of ``s - t`` to the segments for each start t, at once."""
        sk = s[None] - self.x  # (K, m, 3)
        ss = np.einsum("kmc,kmc->km", sk, sk)[self.b]  # |s - x_b|^2
        sd = np.einsum("mc,pmc->pm", s, self.d) - self.xd  # (s - x_b) . d
        yy = ss[None] - 2.0 * np.einsum("tc,pmc->tpm", starts, sk[self.b]) + np.einsum("tc,tc->t", starts, starts)[:, None, None]
        yd = sd[None] - np.einsum("tc,pmc->tpm", starts, self.d)
        _, dist = self._distances(yd, yy)
        return dist.min(axis=1).mean(axis=1)

    def fit(self, s: np.ndarray, t: np.ndarray, tolerance: float) -> tuple[np.ndarray, float]:
        """Gauss-Newton from t: each vertex's nearest segment fixed, t and the places on the
        segments are solved together (the residual of a vertex inside a segment is its part
        across it), until the segments and which vertices sit at their ends repeat or a
        round moves t by at most ``tolerance``.
        Returns (t, the mean squared distance there)."""
        last = None
        for _ in range(SEGMENT_ROUNDS):
            best, lam, r = self.nearest(s, t)
            inside = (lam > 0.0) & (lam < 1.0)
            key = np.concatenate([best, inside])
            if last is not None and np.array_equal(key, last):
                break
            last = key
            d = self.d[best, self.rows] / np.sqrt(self.dd[best, self.rows])[:, None]
            proj = np.eye(3)[None] - inside[:, None, None] * d[:, :, None] * d[:, None, :]  # (m, 3, 3)
            # r = (s - t) - p: the same r with t free is (s - p) - t, across the segment for inside vertices
            z = r + t
            a = proj.sum(axis=0)
            # least squares: characters that differ by a translation leave t free along it (the step keeps it)
            step = np.linalg.lstsq(a, np.einsum("mcd,md->c", proj, z) - a @ t, rcond=1e-12)[0]
            t = t + step
            if np.abs(step).max() <= tolerance:
                break
        best, lam, r = self.nearest(s, t)
        return t, float(np.einsum("mc,mc->m", r, r).mean())


def extent(points: np.ndarray) -> np.ndarray:
    """The bounding box's size along each axis: (3,) for (n, 3) points, (K, 3) for (K, n, 3).

    Reduces one coordinate column at a time: numpy's reduction over the rows of an
    (n, 3) array walks it with a stride of 3 and is several times slower (decision 018).
    """
    return np.stack([points[..., c].max(axis=-1) - points[..., c].min(axis=-1) for c in range(3)], axis=-1)


#: Characters whose centres sit further apart than this fraction of their size do not share
#: one frame: the transition term's levers and the position term would mostly read where
#: they were placed, so the composition turns both off for them, with a note.
FRAME_APART = 0.5


def frame_spread(neutrals: np.ndarray) -> float:
    """How far the characters' centres are from their mean, at most, over their mean bounding-box diagonal."""
    centres = np.stack([neutrals[:, :, c].mean(axis=1) for c in range(3)], axis=1)  # (a column at a time: see extent)
    size = float(np.linalg.norm(extent(neutrals), axis=1).mean())
    return float(np.linalg.norm(centres - centres.mean(axis=0), axis=1).max() / size) if size > 0 else 0.0


def _stride(n: int, most: int) -> slice:
    return slice(None, None, max(1, -(-n // most)))


def frame_shift(target: np.ndarray, neutrals: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """(3,) the translation t for which ``target - t`` lies closest to the segments between
    any two training characters (each character included, as their ends).

    A sculpt painted or sculpted between characters lies on none of them, so the model
    is the segments, not the characters (the nearest character misses a 50/50 blend by
    up to half the two characters' difference). ``sum_i min |target_i - t - p|^2`` over
    the segments' points p has local minima (a wrong t lets vertices pick segments of
    other characters), so it is started from the centroids' difference, from each
    character's own fit ``mean(target - x_k)`` and from each pair's midpoint fit; the
    best ``FRAME_STARTS`` of those (ranked on a coarse stride of the vertices) are refined
    on a finer one (each vertex's nearest segment, then t and the places on the segments
    together) and the best result kept.

    On the benchmark's rough sculpts t lands within 0.04-0.7% of the diagonal of the
    best translation (the sculpt's own mean deviation included; the centroids'
    difference misses it by 1.1-1.4%, ``bench/quality.py``). A training character or a
    blend of two moved by d gives d; ``frame_shift(s + d) = frame_shift(s) + d`` up to rounding.

    target : (n, 3); neutrals : (K, n, 3)
    start : refine from this t alone, without the multi-start
    """
    k, n = neutrals.shape[:2]
    if k > FRAME_CHARACTERS:  # the characters that fit the sculpt best, each moved onto it
        coarse = _stride(n, FRAME_START_SAMPLE)
        r = target[coarse][None] - neutrals[:, coarse]
        r = r - r.mean(axis=1, keepdims=True)
        keep = np.sort(np.argsort(np.einsum("kmc,kmc->k", r, r), kind="stable")[:FRAME_CHARACTERS])
        neutrals, k = neutrals[keep], FRAME_CHARACTERS
    fine = _stride(n, FRAME_SAMPLE)
    s = np.ascontiguousarray(target[fine], dtype=np.float64)
    x = np.ascontiguousarray(neutrals[:, fine], dtype=np.float64)
    if k < 2:
        return s.mean(axis=0) - x[0].mean(axis=0)
    model = _Segments(x)
    tolerance = SEGMENT_TOLERANCE * (float(np.linalg.norm(extent(x.reshape(-1, 3)))) or 1.0)
    if start is not None:
        return model.fit(s, np.asarray(start, dtype=np.float64), tolerance)[0]
    coarse = _stride(n, FRAME_START_SAMPLE)
    sc = np.ascontiguousarray(target[coarse], dtype=np.float64)
    xc = np.ascontiguousarray(neutrals[:, coarse], dtype=np.float64)
    centres = xc.mean(axis=1)
    a, b = np.triu_indices(k, 1)
    starts = sc.mean(axis=0) - np.concatenate([centres.mean(axis=0)[None], centres, 0.5 * (centres[a] + centres[b])])
    score = _Segments(xc).scores(sc, starts)
    best = [starts[i] for i in np.argsort(score, kind="stable")[:FRAME_STARTS]]
    return min((model.fit(s, t0, tolerance) for t0 in best), key=lambda r: r[1])[0]


# -- the frame refined with the composition's own fits -------------------------------------

#: A warm solve keeps the last solve's frame translation while the sculpt's own moves it by at
#: most this fraction of the characters' diagonal: a local edit then leaves every form it did not
#: reach as it was. The frame's estimate is itself good to about 0.04-0.7% of the diagonal (decision 014).
FRAME_HOLD = 2e-3
#: A cold solve refines the frame jointly with the samples' own fits (``refined_frame``) on
#: a stride of at most this many samples, for at most this many rounds, until a round moves
#: it by at most this fraction of the diagonal (a small part of a cold solve: decision 018).
FRAME_ROUND_SAMPLES = 150
FRAME_ROUNDS = 4
FRAME_TOLERANCE = 5e-4
#: Below this misfit (relative to the characters' mean detail energy) a sample is
#: confident whatever the median: exact fits must not be second-guessed.
CONFIDENT_MISFIT = 1e-6


@dataclass(frozen=True)
class PositionTerm:
    """The position term of every sample (the module docstring): the characters' region means
    ``means`` (S, K, 3) (relative to ``centre``), the regions' weights ``mass`` (S,), the (S, n)
    weighted region operator ``op``; ``hold`` and ``tolerance`` are FRAME_HOLD and FRAME_TOLERANCE
    times the characters' diagonal."""

    means: np.ndarray
    mass: np.ndarray
    centre: np.ndarray
    op: sp.csr_matrix
    hold: float
    tolerance: float

    def rows(self, rows: np.ndarray) -> PositionTerm:
        return replace(self, means=self.means[rows], mass=self.mass[rows], op=self.op[rows])

    def over(self, cand: np.ndarray) -> PositionTerm:
        """Each sample's means of its candidate characters ``cand`` (S, T) only."""
        return replace(self, means=self.means[np.arange(len(cand))[:, None], cand])

    def sculpt_means(self, target: np.ndarray, shift: np.ndarray) -> np.ndarray:
        """(S, 3) the sculpt's region means, moved by -shift into the characters' frame."""
        return (self.op @ (target - shift - self.centre)) / self.mass[:, None]

    def with_frame(self, linear: np.ndarray, constant: np.ndarray, y: np.ndarray):
        """The samples' forms with the position term of the sculpt's region means y."""
        return framed(linear, constant, self.mass, self.means, y)


def framed(linear: np.ndarray, constant: np.ndarray, mass: np.ndarray, means: np.ndarray, y: np.ndarray):
    """Forms (linear (S, T), constant (S,)) with the position term of the region means ``y``
    (S, 3), the characters' ``means`` (S, T, 3) and the regions' weights ``mass`` (S,)
    (``PositionTerm.with_frame``, for any rows of it)."""
    return (linear + mass[:, None] * np.einsum("skc,sc->sk", means, y), constant + mass * np.einsum("sc,sc->s", y, y))


def refined_frame(
    pos: PositionTerm, gram, linear, constant, moving, target, shift, fits, subsets, confidence: float, constrained=None, rounds: int = 0
) -> np.ndarray:
    """The frame refined jointly with the samples' own best fits (``frame_step``), on a stride
    of at most ``FRAME_ROUND_SAMPLES`` samples, until a round moves it by at most the term's
    tolerance or after ``rounds`` (default ``FRAME_ROUNDS``). ``frame_shift``'s segments
    between two characters miss a sculpt that blends more of them (2.2-2.5% of the diagonal
    on two of six MakeHuman heads); the composition's own model does not. Only samples the
    confidence step would trust, and no sample a region mask constrains, move the frame: a
    sculpt no character fits there (a seam, a forbidden character) would otherwise pull it
    off where they do fit.

    fits(gram, linear, constant, moving) : (misfit, purity) of every sample over every set
        (``compose.unary_parts``); subsets : the sets' characters (the label table)
    """
    n = gram.shape[0]
    sub = np.arange(0, n, max(1, -(-n // FRAME_ROUND_SAMPLES)))
    part = pos.rows(sub)
    gram, linear, constant = gram[sub], linear[sub], constant[sub]
    moving = None if moving is None else moving.rows(sub)
    for _ in range(rounds or FRAME_ROUNDS):
        y = part.sculpt_means(target, shift)
        lin, const = part.with_frame(linear, constant, y)
        misfit, purity = fits(gram, lin, const, moving)
        best = misfit.min(axis=1)
        use = best <= max(confidence * float(np.median(best)), CONFIDENT_MISFIT) if confidence > 0 else np.ones(len(sub), dtype=bool)
        if constrained is not None:
            use &= ~constrained[sub]
        if not use.any():
            break
        kept = replace(part, means=part.means[use], mass=part.mass[use])
        better = frame_step(
            kept,
            gram[use],
            lin[use],
            const[use],
            (misfit + purity)[use],
            None if moving is None else moving.rows(use),
            y[use],
            shift,
            subsets,
        )
        done = np.abs(better - shift).max() <= pos.tolerance
        shift = better
        if done:
            break
    return shift


def frame_step(pos: PositionTerm, gram, linear, constant, unary, moving, y, shift, subsets) -> np.ndarray:
    """The frame translation that minimises the samples' energy jointly with their weights,
    each sample keeping its best set and the face of the simplex its weights are on: the
    weights are affine in t there and are eliminated, which leaves one 3x3 system.
    y : (S, 3) the sculpt's region means in the frame ``shift`` (``PositionTerm.sculpt_means``)."""
    from .simplex import simplex_lstsq

    best = unary.argmin(axis=1)
    idx = subsets[best]
    n, nk = idx.shape
    rows = np.arange(n)
    g = gram[rows[:, None, None], idx[:, :, None], idx[:, None, :]]
    b = linear[rows[:, None], idx]
    c = constant
    if moving is not None:
        g, b, c = moving.reduce(g, b, c, idx)
    w, _ = simplex_lstsq(g, b, c)
    free = w > 0
    u = free.astype(np.float64)
    eye = np.eye(nk)
    gm = np.where(free[:, :, None] & free[:, None, :], g, 0.0) + eye * (~free)[:, :, None]
    gm = gm + eye * (1e-12 * np.trace(gm, axis1=1, axis2=2))[:, None, None]
    mass = pos.mass
    q = (mass[:, None, None] * pos.means)[rows[:, None], idx] * u[:, :, None]  # -d b / d t
    bm = b * u
    hu = np.linalg.solve(gm, u[:, :, None])[:, :, 0]
    hb = np.linalg.solve(gm, bm[:, :, None])[:, :, 0]
    hq = np.linalg.solve(gm, q)
    eta = np.einsum("sk,sk->s", u, hu)
    beta = np.einsum("skc,sk->sc", q, hu)
    alpha = np.einsum("sk,sk->s", hu, bm) - 1.0
    r = mass[:, None] * y
    lhs = mass.sum() * np.eye(3) - np.einsum("skc,skd->cd", q, hq) + np.einsum("sc,sd,s->cd", beta, beta, 1.0 / eta)
    rhs = r.sum(axis=0) - np.einsum("skc,sk->c", q, hb) + np.einsum("s,sc,s->c", alpha, beta, 1.0 / eta)
    return shift + np.linalg.lstsq(lhs, rhs, rcond=1e-12)[0]
