"""The quality benchmark's cases inside a studio library: the pruned label search against the exhaustive one (issue 25).

    python bench/libraries.py [--sizes 8 16 20 50] [--libraries faces featured] [--grid-sizes 16 20 50] [--grid-libraries faces featured ict anny]

The procedural cases of bench/quality.py (patchwork, mixed: a new face made
of 8 characters, with the truth of its neutral and expressions) with the 8
characters hidden in a library of K: K - 8 more procedural characters of the
same family (other proportions, their own expressions) join the training set,
so the composition must find the right ones among them. For each K and both
searches (exhaustive where it can still run, K <= 20): the labelling energy,
the neutral's error over the global blend's, the expressions' error over the
best baseline's (as bench/quality.py: nearest character, global blend,
deformation transfer of the nearest), the dominant character's accuracy, and the
compose time. One run, this machine. Two libraries (issue 39, see bench/scaling.py): ``faces``, the
extra characters of the family's proportions (``random_params``), and ``featured``, proportions
drawn wider (``wide_params``) with each extra character's own local features (``local_features``),
whose labelling has many more boundaries for the pruned search's shared pool.
Targets: at K = 50, expressions <= 0.8x the best baseline, neutral <= 0.6x the global blend.

Then bench/scaling.py's own libraries (``faces``, ``featured``, ``ict``: the same characters and
Dirichlet sculpt as its K grids, composed in-process, no truth): the pruned search's labelling
energy against the exhaustive one's where the exhaustive search runs (K <= 20), the compose time
of each and what the shared pool did (``--grid-sizes``, ``--grid-libraries``; ``--grid-sizes``
with no size skips them).
"""

from __future__ import annotations

import _fixtures  # noqa: F401  (tests/procedural.py on the path)
import argparse
import os
import sys
import time
import numpy as np

import quality as q  # noqa: E402
import scaling  # noqa: E402

from blendsynth import Expression, Inbetween, SynthOptions  # noqa: E402
from blendsynth.model import CharacterSet  # noqa: E402
from procedural import EXPRESSIONS, character_points, expression_points, local_features, random_params, wide_params  # noqa: E402


#: The baselines quality.py's "best baseline" is the best of (the position blend uses our own weights).
INDEPENDENT = ("nearest character", "global blend", "deformation transfer (nearest)")


def in_library(case: dict, size: int, seed: int = 99, library: str = "faces") -> dict:
    """The case with its characters among ``size`` (the extra ones after them), of ``library``
    ("faces" or "featured": wider proportions, each its own local features)."""
    extra = size - case["chars"].n_characters
    if extra <= 0:
        return case
    layout = case["layout"]
    params = (wide_params if library == "featured" else random_params)(extra, seed=seed)
    features = local_features(layout, extra, seed=seed) if library == "featured" else np.zeros((extra, layout.topology.n_points, 3))
    names = list(case["chars"].names) + [f"lib{k:03d}" for k in range(extra)]
    plain = [character_points(layout, p) for p in params]  # the expressions move the features along
    neutrals = list(case["chars"].neutrals) + [c + f for c, f in zip(plain, features)]
    chars = CharacterSet.build(names, neutrals, layout.topology)
    exprs = []
    for e in case["exprs"]:
        off = dict(e.offsets)
        for nm, p, c in zip(names[-extra:], params, plain):
            off[nm] = expression_points(layout, p, e.name) - c
        ibs = []
        for ib in e.inbetweens:
            o = dict(ib.offsets)
            for nm, p, c in zip(names[-extra:], params, plain):
                o[nm] = expression_points(layout, p, e.name, ib.weight) - c
            ibs.append(Inbetween(ib.name, ib.weight, o))
        exprs.append(Expression(e.name, off, tuple(ibs)))
    assert [e.name for e in exprs] == list(EXPRESSIONS)
    w = np.zeros((len(case["weights"]), size))
    w[:, : case["weights"].shape[1]] = case["weights"]
    return dict(case, chars=chars, exprs=exprs, weights=w)


def row(case: dict, search: str) -> dict:
    t = time.perf_counter()
    m, comp = q.run_blendsynth(case, SynthOptions(label_search=search))
    m["compose_seconds"] = sum(comp.report.timings.values())
    m["energy"] = comp.report.bp_energy
    m["pool"] = comp.report.to_dict()["pool"]  # (SolverReport.pool is a PoolStats, None without a pool)
    m["wall"] = time.perf_counter() - t
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[8, 16, 20, 50], help="K of the quality cases' libraries (none: skip them)")
    ap.add_argument("--libraries", nargs="+", choices=("faces", "featured"), default=["faces", "featured"])
    ap.add_argument("--grid-sizes", type=int, nargs="*", default=[16, 20, 50], help="K of bench/scaling.py's libraries")
    ap.add_argument("--grid-libraries", nargs="+", choices=scaling.LIBRARIES, default=list(scaling.LIBRARIES))
    args = ap.parse_args(argv)
    print(f"the quality cases in a library ({time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores)")
    for library, kind in ((lib, kind) for lib in args.libraries if args.sizes for kind in ("patchwork", "mixed")):
        base = q.procedural_case(kind)
        print(
            f"\n== {kind} in {library}: neutral / global blend's, expressions / best baseline's, dominant accuracy, energy (/ exhaustive), compose time"
        )
        for size in args.sizes:
            case = in_library(base, size, library=library)
            ours = {s: row(case, s) for s in (("exhaustive", "pruned") if size <= 20 else ("pruned",))}
            baselines = q.run_baselines(case, _weights(case, ours))
            best = min(baselines[b]["expressions"] for b in INDEPENDENT)
            glob = baselines["global blend"]["neutral"]
            for search, m in ours.items():
                ratio = f" ({m['energy'] / ours['exhaustive']['energy']:.4f}x)" if "exhaustive" in ours else ""
                print(
                    f"  K={size:3d} {search:10s}: neutral {m['neutral'] / glob:.2f}x, expressions {m['expressions'] / best:.2f}x, "
                    f"inbetweens {m['inbetweens']:.4f}, dominant {m.get('dominant_accuracy', float('nan')) * 100:.1f}%, "
                    f"energy {m['energy']:.4f}{ratio}, compose {m['compose_seconds']:.2f} s, pool {_pool(m)}"
                )
    for library in args.grid_libraries if args.grid_sizes else ():
        grid_rows(library, args.grid_sizes)
    return 0


def grid_rows(library: str, sizes: list[int]) -> None:
    """bench/scaling.py's ``library`` at each K of ``sizes`` (its characters and sculpt at ~12k
    points): each search's labelling energy (the pruned against the exhaustive where it runs), compose time, pool."""
    from blendsynth import compose

    print(f"\n== bench/scaling.py's {library} (its sculpt): energy (pruned / exhaustive), compose time, pool")
    for size in sizes:
        chars, _, _ = scaling.library_characters(scaling.GRIDS["12k"], size, library)
        sculpt = scaling.sculpt_points(chars)
        ours = {}
        for search in ("exhaustive", "pruned") if size <= 20 else ("pruned",):
            t = time.perf_counter()
            report = compose(chars, sculpt, SynthOptions(label_search=search)).report
            ours[search] = dict(
                energy=report.bp_energy, seconds=time.perf_counter() - t, pool=None if report.pool is None else report.pool.to_json()
            )
        for search, m in ours.items():
            ratio = f" ({m['energy'] / ours['exhaustive']['energy']:.4f}x)" if "exhaustive" in ours else ""
            print(f"  K={size:3d} {search:10s}: energy {m['energy']:.4f}{ratio}, compose {m['seconds']:.2f} s, pool {_pool(m)}")


def _pool(m: dict) -> str:
    """What the region rounds did: their rounds (those with belief propagation), largest list,
    samples searched (all rounds), fits, seconds."""
    p = m.get("pool") or {}  # the report's "pool" (none: the exhaustive search)
    if not p:
        return "-"
    return f"{p['rounds']:.0f} rounds ({p['propagated']:.0f} propagated), {p['sets']:.0f} sets, {p['samples']:.0f} samples, {p['fitted']:.0f} fits, {p['seconds']:.2f} s"


def _weights(case, ours):
    """The composition weights the position-blend baseline uses (the first search's)."""
    search = next(iter(ours))
    from blendsynth import compose

    return compose(case["chars"], case["sculpt"], SynthOptions(label_search=search)).weights


if __name__ == "__main__":
    sys.exit(main())
