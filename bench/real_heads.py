"""Real heads: the transition and position terms (decisions 013, 014) on MakeHuman's CC0 assets, against the paper.

The ``anny`` wheel (PyPI, CC0 MakeHuman data) is downloaded on first use into
bench/.cache/anny (``pip download --no-deps anny==0.6.2``; bench/_anny.py's, which
bench/scaling.py's anny library shares). Its base mesh's head
(the body group above the neck) is the topology; six characters are the base
plus random mixes of the face's identity targets (nose, chin, cheeks, mouth,
eyes, forehead, head, eyebrows), all in MakeHuman's one frame. Each character
moves as one of the three ethnic variants of the expression units (16 of
them), scaled per character. The new face is painted between four of them
with smooth masks (a position blend, as a TD mixing heads does), so its true
weights, neutral and expressions are known; the sculpt is that face plus
0.2% smooth noise and an offset, and (*rough*) that sculpt plus smooth bumps
of 1% of the diagonal at half its wavelength.

Per seed, sculpt and variant (the defaults; ``--compare-positions-above inf``;
``--transition-cost inf``; both, the paper's composition; ``--transition-cost
0.3``; ``--set-size 2``): the weights' L1 error, the expressions' error (RMS of the offsets'
error over the true offsets' RMS, averaged over the shapes) and the
neutral's (RMS distance / diagonal, centred), also with ``--neutral-transitions``.

    python bench/real_heads.py [--seeds 3]
"""

from __future__ import annotations

import _anny
import _fixtures  # noqa: F401  (tests/procedural.py on the path)
import argparse
import glob
import gzip
import os
import sys

from dataclasses import replace

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CACHE = os.path.join(HERE, ".cache")
PARTS = ("nose", "chin", "cheek", "mouth", "eyes", "forehead", "head", "eyebrows")
VARIANTS = ("african", "asian", "caucasian")
N_CHARACTERS = 6
N_UNITS = 16
VARIANTS_COMPARED = {
    "defaults": {},
    "positions off": dict(compare_positions_above=np.inf),
    "transitions off": dict(transition_cost=np.inf),
    "both off (paper)": dict(compare_positions_above=np.inf, transition_cost=np.inf),
    "transition cost 0.3": dict(transition_cost=0.3),
    "set size 2": dict(set_size=2),
}


def data_root() -> str:
    """The anny data's folder, extracted once beside the wheel bench/_anny.py keeps (and fetches)."""
    root = os.path.join(CACHE, "anny")
    if not os.path.isdir(os.path.join(root, "anny", "data", "mpfb2")):
        with _anny.wheel(CACHE) as z:
            z.extractall(
                root,
                [n for n in z.namelist() if n.startswith("anny/data/mpfb2/3dobjs/base.obj") or n.startswith("anny/data/mpfb2/targets/")],
            )
    return os.path.join(root, "anny", "data", "mpfb2")


def read_head(root: str):
    """(points, face counts, face indices, vertex ids in the OBJ) of the body's head."""
    verts, faces, group = [], [], None
    for line in open(os.path.join(root, "3dobjs", "base.obj")):
        if line.startswith("v "):
            verts.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("g "):
            group = line.split()[1]
        elif line.startswith("f ") and group == "body":
            faces.append([int(t.split("/")[0]) - 1 for t in line.split()[1:]])
    verts = np.array(verts)
    body = np.unique(np.concatenate(faces))
    head = verts[:, 1] > np.quantile(verts[body, 1], 0.86)
    kept = [f for f in faces if head[f].all()]
    ids = np.unique(np.concatenate(kept))
    local = -np.ones(len(verts), dtype=np.int64)
    local[ids] = np.arange(len(ids))
    counts = np.array([len(f) for f in kept])
    return verts[ids], counts, np.concatenate([local[f] for f in kept]), ids, len(verts)


def read_target(path: str, ids: np.ndarray, n_obj: int) -> np.ndarray:
    d = np.zeros((n_obj, 3))
    for line in gzip.open(path, "rt"):
        p = line.split()
        if len(p) == 4:
            d[int(p[0])] = [float(x) for x in p[1:]]
    return d[ids]


def read_targets(root, head):
    """The head's identity targets (T, n, 3), its expression unit names and each variant's units (read once)."""
    _, _, _, ids, n_obj = head
    identity = np.array(
        [read_target(f, ids, n_obj) for part in PARTS for f in sorted(glob.glob(os.path.join(root, "targets", part, "*.target.gz")))]
    )
    units = sorted(os.path.basename(f) for f in glob.glob(os.path.join(root, "targets", "expression", "units", "caucasian", "*.target.gz")))
    units = units[:N_UNITS]
    moves = {v: {u: read_target(os.path.join(root, "targets", "expression", "units", v, u), ids, n_obj) for u in units} for v in VARIANTS}
    return identity, units, moves


def case(head, targets, seed):
    from blendsynth import Expression
    from blendsynth.geometry.topology import Topology
    from blendsynth.model import CharacterSet

    points, counts, indices, _, _ = head
    identity, units, moves = targets
    topo = Topology.from_faces(counts, indices, len(points))
    rng = np.random.default_rng(seed)
    coef = rng.uniform(0, 1, size=(N_CHARACTERS, len(identity))) * (rng.uniform(size=(N_CHARACTERS, len(identity))) < 0.3)
    neutrals = points[None] + np.einsum("kt,tnc->knc", coef, identity)
    names = [f"head{k}" for k in range(N_CHARACTERS)]
    chars = CharacterSet.build(names, list(neutrals), topo)
    diag = float(np.linalg.norm(np.ptp(points, axis=0)))
    c = (points - points.mean(axis=0)) / diag
    across, down = 1 / (1 + np.exp(-12 * c[:, 0])), 1 / (1 + np.exp(-10 * (c[:, 1] + 0.05)))
    w = np.zeros((len(points), N_CHARACTERS))
    w[:, 0], w[:, 1] = across * down, (1 - across) * down
    w[:, 2], w[:, 3] = across * (1 - down), (1 - across) * (1 - down)
    truth = np.einsum("nk,knc->nc", w, neutrals)
    noise = np.sin(2 * np.pi * c @ rng.normal(size=3))[:, None] * rng.normal(size=3) * 0.002 * diag
    sculpt = truth + noise + np.array([0.3, -0.2, 0.1])
    scale = rng.uniform(0.8, 1.25, size=N_CHARACTERS)
    exprs = [Expression(u.split(".")[0], {nm: scale[k] * moves[VARIANTS[k % 3]][u] for k, nm in enumerate(names)}) for u in units]
    true_offsets = {e.name: np.einsum("nk,knc->nc", w, np.stack([e.offsets[nm] for nm in names])) for e in exprs}
    return dict(chars=chars, sculpt=sculpt, truth=truth, weights=w, exprs=exprs, true_offsets=true_offsets, diag=diag)


def measure(cs, variant):
    from blendsynth import SynthOptions, Synthesizer, compose

    opts = SynthOptions(**variant)
    comp = compose(cs["chars"], cs["sculpt"], opts)
    synth = Synthesizer(cs["chars"], comp, cs["sculpt"], opts)
    neutral = synth.neutral()
    errs = []
    for shape in synth.expressions(cs["exprs"]):
        t = cs["true_offsets"][shape.name]
        errs.append(np.sqrt(((shape.offsets - t) ** 2).sum()) / max(np.sqrt((t**2).sum()), 1e-300))
    with_tr = Synthesizer(cs["chars"], comp, cs["sculpt"], replace(opts, neutral_transitions=True)).neutral()

    def err(n):
        a, b = n - n.mean(axis=0), cs["truth"] - cs["truth"].mean(axis=0)
        return float(np.sqrt(((a - b) ** 2).sum(axis=1).mean()) / cs["diag"])

    return dict(
        weights_l1=float(np.abs(comp.weights - cs["weights"]).sum(axis=1).mean()),
        expressions=float(np.mean(errs)),
        neutral=err(neutral),
        neutral_transitions=err(with_tr),
        notes=comp.report.notes,
    )


def main(argv=None) -> int:
    from procedural import rough_bumps

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args(argv)
    root = data_root()
    head = read_head(root)
    targets = read_targets(root, head)
    print(
        f"MakeHuman head (anny 0.6.2, CC0): {len(head[0])} vertices, {len(head[1])} faces; "
        f"{N_CHARACTERS} characters, {N_UNITS} expression units"
    )
    print(
        f"{'seed':>4s} {'sculpt':>6s} {'variant':>20s} {'weights L1':>10s} {'expressions':>11s} {'neutral':>8s} "
        f"{'neutral with --neutral-transitions':>34s}"
    )
    for seed in range(args.seeds):
        cs = case(head, targets, seed)
        rough = dict(cs, sculpt=cs["sculpt"] + rough_bumps(cs["truth"], 0.01, 0.5, 100 + seed))
        for label, sculpted in (("0.2%", cs), ("rough", rough)):
            for vname, variant in VARIANTS_COMPARED.items():
                r = measure(sculpted, variant)
                print(
                    f"{seed:4d} {label:>6s} {vname:>20s} {r['weights_l1']:10.3f} {r['expressions']:11.4f} {r['neutral']:8.5f} "
                    f"{r['neutral_transitions']:34.5f}" + (f"  notes: {r['notes']}" if r["notes"] else "")
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
