"""The defaults of two checkouts on the quality benchmark's sculpts, scored alike.

    python bench/compare_quality.py OTHER_SRC

OTHER_SRC is another checkout's ``src`` folder (e.g. a ``git worktree`` of an
earlier commit; a checkout from before the schemas shipped in the package needs
``src/blendsynth/_schemas`` linked to its ``schemas/``). Both procedural cases
of ``bench/quality.py`` (patchwork, mixed), at every roughness and near-exact,
are handed to each side as plain arrays; each side composes and synthesizes
with its own defaults in its own process, and this checkout's metrics score
both. It answers "no worse than commit X's defaults at every roughness" (issue
9's expressions and inbetweens) and prints the rows where this checkout is worse.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile


def side(cases_path: str, out_path: str) -> None:
    """One checkout's defaults on every sculpt (only blendsynth's public API: any version)."""
    from blendsynth import Expression, Inbetween, SynthOptions, Synthesizer, compose
    from blendsynth.geometry.topology import Topology
    from blendsynth.model import CharacterSet

    with open(cases_path, "rb") as f:
        cases = pickle.load(f)
    results = {}
    for kind, (base, sculpts) in cases.items():
        topo = Topology.from_faces(base["counts"], base["indices"], base["n"])
        chars = CharacterSet.build(base["names"], base["neutrals"], topo)
        exprs = [Expression(n, o, tuple(Inbetween(i, w, io) for i, w, io in ibs)) for n, o, ibs in base["exprs"]]
        for row, sculpt in sculpts.items():
            comp = compose(chars, sculpt, SynthOptions())
            synth = Synthesizer(chars, comp, sculpt, SynthOptions())
            shapes = {}
            for sh in synth.expressions(exprs):
                shapes[sh.name] = sh.offsets
                for ib in sh.inbetweens:
                    shapes[f"{sh.name}/{ib.name}"] = ib.offsets
            results[(kind, row)] = (synth.neutral(), shapes, comp.weights)
    with open(out_path, "wb") as f:
        pickle.dump(results, f)


def main(argv) -> int:
    if len(argv) == 3 and argv[0] == "--side":
        side(argv[1], argv[2])
        return 0
    if len(argv) != 1:
        print(__doc__)
        return 2
    other = os.path.abspath(argv[0])
    import baselines as bl
    import quality as q

    cases, full = {}, {}
    for kind in ("patchwork", "mixed"):
        case = q.procedural_case(kind)
        topo = case["chars"].topology
        base = dict(
            names=list(case["chars"].names),
            neutrals=list(case["chars"].neutrals),
            counts=topo.face_counts,
            indices=topo.face_indices,
            n=topo.n_points,
            exprs=[(e.name, e.offsets, [(ib.name, ib.weight, ib.offsets) for ib in e.inbetweens]) for e in case["exprs"]],
        )
        sculpts = q.rough_sculpts(case)
        sculpts["near-exact"] = case["sculpt"]
        cases[kind], full[kind] = (base, sculpts), case
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "cases.pkl")
        with open(path, "wb") as f:
            pickle.dump(cases, f)
        got = {}
        for name, env in (("other", dict(os.environ, PYTHONPATH=other)), ("this", dict(os.environ))):
            out = os.path.join(folder, f"{name}.pkl")
            subprocess.run([sys.executable, os.path.abspath(__file__), "--side", path, out], check=True, env=env, cwd=folder)
            with open(out, "rb") as f:
                got[name] = pickle.load(f)
    print(f"other = {other}; this = this checkout. Columns: other -> this (this / other)")
    worse = []
    for kind, case in full.items():
        print(f"\n{kind}: {'sculpt':16s} | {'expressions':28s} | {'inbetween':28s} | dominant %      | neutral / global blend")
        for row, sculpt in cases[kind][1].items():
            c = dict(case, sculpt=sculpt)
            gw = bl.global_weights(c["chars"], sculpt)
            glob = q.metrics(c, bl.global_blend_neutral(c["chars"], sculpt, gw), q.blended_offsets(c, gw))["neutral"]
            m = {name: q.metrics(c, *got[name][(kind, row)]) for name in got}
            cells = []
            for key in ("expressions", "inbetweens"):
                a, b = m["other"][key], m["this"][key]
                cells.append(f"{a:.4f} -> {b:.4f} ({b / a:.2f}x)".ljust(28))
                if b > a:
                    worse.append(f"{kind} {row} {key}: {a:.4f} -> {b:.4f} (+{100 * (b / a - 1):.0f}%)")
            dom = f"{100 * m['other']['dominant_accuracy']:5.1f} -> {100 * m['this']['dominant_accuracy']:5.1f}"
            neu = f"{m['other']['neutral'] / glob:.2f} -> {m['this']['neutral'] / glob:.2f}"
            print(f"{'':{len(kind) + 1}s} {row:16s} | {cells[0]} | {cells[1]} | {dom} | {neu}")
    print("\nworse here than there:" + ("".join(f"\n  {w}" for w in worse) if worse else " none"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
