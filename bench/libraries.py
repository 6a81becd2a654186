"""The quality benchmark's cases inside a studio library: the pruned label search against the exhaustive one (issue 25).

    python bench/libraries.py [--sizes 8 16 20 50]

The procedural cases of bench/quality.py (patchwork, mixed: a new face made
of 8 characters, with the truth of its neutral and expressions) with the 8
characters hidden in a library of K: K - 8 more procedural characters of the
same family (other proportions, their own expressions) join the training set,
so the composition must find the right ones among them. For each K and both
searches (exhaustive where it can still run, K <= 20): the labelling energy,
the neutral's error over the global blend's, the expressions' error over the
best baseline's (as bench/quality.py: nearest character, global blend,
deformation transfer of the nearest), the dominant character's accuracy, and the
compose time. One run, this machine.
Targets: at K = 50, expressions <= 0.8x the best baseline, neutral <= 0.6x the global blend.
"""

from __future__ import annotations

import _fixtures  # noqa: F401  (tests/procedural.py on the path)
import argparse
import os
import sys
import time
import numpy as np

import quality as q  # noqa: E402

from blendsynth import Expression, Inbetween, SynthOptions  # noqa: E402
from blendsynth.model import CharacterSet  # noqa: E402
from procedural import EXPRESSIONS, character_points, expression_points, random_params  # noqa: E402


#: The baselines quality.py's "best baseline" is the best of (the position blend uses our own weights).
INDEPENDENT = ("nearest character", "global blend", "deformation transfer (nearest)")


def in_library(case: dict, size: int, seed: int = 99) -> dict:
    """The case with its characters among ``size`` (the extra ones after them)."""
    extra = size - case["chars"].n_characters
    if extra <= 0:
        return case
    layout = case["layout"]
    params = random_params(extra, seed=seed)
    names = list(case["chars"].names) + [f"lib{k:03d}" for k in range(extra)]
    neutrals = list(case["chars"].neutrals) + [character_points(layout, p) for p in params]
    chars = CharacterSet.build(names, neutrals, layout.topology)
    exprs = []
    for e in case["exprs"]:
        off = dict(e.offsets)
        for nm, p, c in zip(names[-extra:], params, neutrals[-extra:]):
            off[nm] = expression_points(layout, p, e.name) - c
        ibs = []
        for ib in e.inbetweens:
            o = dict(ib.offsets)
            for nm, p, c in zip(names[-extra:], params, neutrals[-extra:]):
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
    m["wall"] = time.perf_counter() - t
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[8, 16, 20, 50])
    args = ap.parse_args(argv)
    print(f"the quality cases in a library ({time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores)")
    for kind in ("patchwork", "mixed"):
        base = q.procedural_case(kind)
        print(f"\n== {kind}: neutral / global blend's, expressions / best baseline's, dominant accuracy, energy, compose time")
        for size in args.sizes:
            case = in_library(base, size)
            ours = {s: row(case, s) for s in (("exhaustive", "pruned") if size <= 20 else ("pruned",))}
            baselines = q.run_baselines(case, _weights(case, ours))
            best = min(baselines[b]["expressions"] for b in INDEPENDENT)
            glob = baselines["global blend"]["neutral"]
            for search, m in ours.items():
                print(
                    f"  K={size:3d} {search:10s}: neutral {m['neutral'] / glob:.2f}x, expressions {m['expressions'] / best:.2f}x, "
                    f"inbetweens {m['inbetweens']:.4f}, dominant {m.get('dominant_accuracy', float('nan')) * 100:.1f}%, "
                    f"energy {m['energy']:.4f}, compose {m['compose_seconds']:.2f} s"
                )
    return 0


def _weights(case, ours):
    """The composition weights the position-blend baseline uses (the first search's)."""
    search = next(iter(ours))
    from blendsynth import compose

    return compose(case["chars"], case["sculpt"], SynthOptions(label_search=search)).weights


if __name__ == "__main__":
    sys.exit(main())
