"""Quality benchmark: blendsynth against ground truth and against the alternatives.

Ground truth (deterministic from seeds, see ``tests/procedural.py``): a family
of procedural faces whose expressions depend on each face's own proportions
(a jaw hinge placed by the face's height and depth, mouth corners moving with
the mouth's width, eyeballs as separate components rotating about their own
centres). A *new* character blends the training characters' **proportions**
vertex by vertex with a known weight field W, so its true neutral and its
true expressions (and the jawOpen inbetween at 0.5, which is the half-angle
rotation, not half the offsets) are known. Its sculpt = true neutral + smooth
low-frequency noise + an offset in space.

Cases:
- ``patchwork``: W piecewise constant (forehead/eyes, nose/cheeks, mouth, chin,
  eyeballs each from one character): the composite-editor use;
- ``mixed``: W smooth, regions blending two or three characters;
- ``ict``: the ICT face region: characters are identities from the PCA modes,
  the target another identity; expressions are ICT's generic deltas, so the
  true offsets are those deltas exactly.

Methods: blendsynth with its defaults and variants (to choose the defaults),
the true-label bound (true candidate sets imposed, weights fitted), and the
baselines of ``baselines.py``.

    python bench/quality.py [--json PATH] [--quick]    # the committed record: --json bench/results/quality.json
"""

from __future__ import annotations

import _fixtures  # noqa: F401  (tests/procedural.py on the path)
import argparse
import json
import os
import sys
import time
from dataclasses import replace

import numpy as np

import baselines as bl  # noqa: E402

from blendsynth import Expression, Inbetween, SynthOptions, Synthesizer, compose  # noqa: E402
from blendsynth.geometry.bp import LabelSpace  # noqa: E402
from blendsynth.model import CharacterSet  # noqa: E402
from procedural import (  # noqa: E402
    EXPRESSIONS,
    character_points,
    expression_points,
    face_layout,
    random_params,
    rough_bumps,
)

K = 8
GRID = 80
#: The full run's results, committed (``--json bench/results/quality.json`` rewrites them).
COMMITTED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "quality.json")


# ----------------------------------------------------------------------------- cases
def smooth_noise(points, amplitude, seed):
    rng = np.random.default_rng(seed)
    p = (points - points.mean(axis=0)) / np.ptp(points, axis=0).max()
    out = np.zeros_like(points)
    for _ in range(4):
        f = rng.normal(size=3) * 2.5
        out += np.sin(p @ f + rng.uniform(0, 6.3))[:, None] * rng.normal(size=3)
    return amplitude * out / 4


def band_smooth(layout, w, rings):
    """Average weight rows over the face's 1-rings ``rings`` times (graph diffusion)."""
    import scipy.sparse as sp

    n_face = len(layout.uv)
    adj = layout.topology.adjacency[:n_face][:, :n_face]
    op = sp.diags(1.0 / (np.asarray(adj.sum(axis=1)).ravel() + 1.0)) @ (adj + sp.identity(n_face))
    for _ in range(rings):
        w = op @ w
    return w


#: Where every benchmark sculpt stands relative to the characters (a translation test).
SCULPT_OFFSET = np.array([3.0, -2.0, 1.0])


def true_face(layout, per_vertex):
    """The new face of per-vertex proportions: its neutral, true expression offsets
    (and the jawOpen inbetween at 0.5, the half-angle rotation) and its diagonal."""
    true_neutral = character_points(layout, per_vertex)
    truth = {e: expression_points(layout, per_vertex, e) - true_neutral for e in EXPRESSIONS}
    truth["jawOpen/half"] = expression_points(layout, per_vertex, "jawOpen", 0.5) - true_neutral
    return true_neutral, truth, float(np.linalg.norm(np.ptp(true_neutral, axis=0)))


def procedural_case(kind: str, seed: int = 0):
    layout = face_layout(GRID, GRID, eyeballs=True, sphere_res=10)
    params = random_params(K, seed=17)
    n = layout.topology.n_points
    n_face = len(layout.uv)
    u, v = layout.uv[:, 0], layout.uv[:, 1]
    w = np.zeros((n, K))
    if kind == "patchwork":
        region = np.select([v > 0.15, (v > -0.25) & (np.abs(u) < 0.45), v > -0.25, v > -0.65], [0, 1, 2, 3], default=4)
        region_face = np.array([6, 2, 5, 3, 1])[region]
        w[np.arange(n_face), region_face] = 1
        # a narrow blend band between regions (a few edges wide), so the true
        # face is continuous: pure inside every region, mixed only at seams
        w[:n_face] = band_smooth(layout, w[:n_face], rings=3)
    else:
        # four regions blending two characters each, with compact support, over
        # a base character: pure where no region reaches (the face's rim), so
        # the dominant character can be scored here too
        centres = np.array([[0, 0.6], [-0.5, 0.0], [0.5, 0.0], [0, -0.6]])
        which = np.array([[6, 2], [5, 3], [1, 7], [3, 0]])
        total = np.zeros(n_face)
        for c, (a, b) in zip(centres, which):
            g = np.clip(1 - ((u - c[0]) ** 2 + (v - c[1]) ** 2) / 0.3, 0, 1) ** 2
            t = 0.5 + 0.5 * np.tanh(3 * u + v)
            w[:n_face, a] += g * t
            w[:n_face, b] += g * (1 - t)
            total += g
        w[:n_face, 4] += np.clip(1 - total, 0, None)
        w[:n_face] /= w[:n_face].sum(axis=1, keepdims=True)
    w[layout.eyeball == 0, 4] = 1  # eyeballs: each from one character (they stay spheres)
    w[layout.eyeball == 1, 4] = 1
    per_vertex = w @ params
    names = [f"char{k}" for k in range(K)]
    neutrals = [character_points(layout, p) for p in params]
    chars = CharacterSet.build(names, neutrals, layout.topology)
    true_neutral, truth, diag = true_face(layout, per_vertex)
    exprs = []
    for e in EXPRESSIONS:
        off = {nm: expression_points(layout, p, e) - c for nm, p, c in zip(names, params, neutrals)}
        ibs = ()
        if e == "jawOpen":
            half = {nm: expression_points(layout, p, e, 0.5) - c for nm, p, c in zip(names, params, neutrals)}
            ibs = (Inbetween("half", 0.5, half),)
        exprs.append(Expression(e, off, ibs))
    sculpt = true_neutral + smooth_noise(true_neutral, 0.004 * diag, seed) + SCULPT_OFFSET
    pure = w.max(axis=1) > 1 - 1e-12
    return dict(
        chars=chars,
        exprs=exprs,
        sculpt=sculpt,
        true_neutral=true_neutral,
        truth=truth,
        weights=w,
        pure=pure,
        diag=diag,
        layout=layout,
        params=params,
        per_vertex=per_vertex,
    )


def ict_case(path: str, seed: int = 0):
    d = np.load(path)
    from blendsynth.geometry.topology import Topology

    faces = d["faces"]
    topo = Topology.from_faces(np.full(len(faces), 4), faces.ravel(), len(d["neutral"]))
    rng = np.random.default_rng(seed)
    modes = d["identity_modes"][:30].astype(np.float64)
    base = d["neutral"].astype(np.float64)
    neutrals = [base + np.einsum("m,mnc->nc", rng.normal(size=30), modes) + rng.normal(size=3) * 20 for _ in range(K)]
    chars = CharacterSet.build([f"id{k}" for k in range(K)], neutrals, topo)
    true_neutral = base + np.einsum("m,mnc->nc", rng.normal(size=30), modes)
    names = [str(x) for x in d["expression_names"]][:12]
    deltas = d["expression_deltas"][:12].astype(np.float64)
    exprs = [Expression(nm, {c: dl for c in chars.names}) for nm, dl in zip(names, deltas)]
    truth = dict(zip(names, deltas))
    diag = float(np.linalg.norm(np.ptp(true_neutral, axis=0)))
    sculpt = true_neutral + smooth_noise(true_neutral, 0.002 * diag, seed)
    return dict(chars=chars, exprs=exprs, sculpt=sculpt, true_neutral=true_neutral, truth=truth, weights=None, pure=None, diag=diag)


# ----------------------------------------------------------------------------- metrics
def interior(topo, pure, dominant, rings=2):
    ok = pure.copy()
    e = topo.edges
    for _ in range(rings):
        bad = ~ok[e[:, 0]] | ~ok[e[:, 1]] | (dominant[e[:, 0]] != dominant[e[:, 1]])
        nxt = ok.copy()
        nxt[e[bad].ravel()] = False
        ok = nxt
    return ok


def metrics(case, neutral, shapes, weights=None, seconds=0.0):
    t = case["true_neutral"]
    a = neutral - neutral.mean(axis=0)
    b = t - t.mean(axis=0)
    out = {"neutral": float(np.sqrt(((a - b) ** 2).sum(axis=1).mean()) / case["diag"]), "seconds": seconds}
    errs = {}
    static_leak = 0.0
    for name, true in case["truth"].items():
        got = shapes[name]
        errs[name] = float(np.sqrt(((got - true) ** 2).sum()) / max(np.sqrt((true**2).sum()), 1e-300))
        base, _, ib = name.partition("/")
        expr = next(e for e in case["exprs"] if e.name == base)
        src = expr.offsets if not ib else next(x for x in expr.inbetweens if x.name == ib).offsets
        static = np.all([np.all(o == 0, axis=1) for o in src.values()], axis=0)
        if static.any():
            static_leak = max(static_leak, float(np.abs(got[static]).max()) / case["diag"])
    main = [v for k, v in errs.items() if "/" not in k]
    out["expressions"] = float(np.mean(main))
    out["inbetweens"] = float(np.mean([v for k, v in errs.items() if "/" in k])) if any("/" in k for k in errs) else None
    out["per_expression"] = errs
    out["static_leak"] = static_leak
    if weights is not None and case["weights"] is not None:
        w = case["weights"]
        out["weights_l1"] = float(np.abs(weights - w).sum(axis=1).mean())
        inside = interior(case["chars"].topology, case["pure"], w.argmax(axis=1))
        if inside.any():
            out["dominant_accuracy"] = float((weights.argmax(axis=1)[inside] == w.argmax(axis=1)[inside]).mean())
    return out


# ----------------------------------------------------------------------------- methods
def synthesized_shapes(synth, exprs):
    """{expression or expression/inbetween: offsets} of every expression ``synth`` synthesizes."""
    shapes = {}
    for s in synth.expressions(exprs):
        shapes[s.name] = s.offsets
        for ib in s.inbetweens:
            shapes[f"{s.name}/{ib.name}"] = ib.offsets
    return shapes


def character_shapes(exprs, name, transfer=lambda offsets: offsets):
    """{expression or expression/inbetween: transfer(character ``name``'s offsets)} (the baselines' shapes)."""
    shapes = {}
    for e in exprs:
        shapes[e.name] = transfer(e.offsets[name])
        for ib in e.inbetweens:
            shapes[f"{e.name}/{ib.name}"] = transfer(ib.offsets[name])
    return shapes


def run_blendsynth(case, options, vertex_labels=None):
    t = time.perf_counter()
    comp = compose(case["chars"], case["sculpt"], options, vertex_labels=vertex_labels)
    synth = Synthesizer(case["chars"], comp, case["sculpt"], options)
    neutral = synth.neutral()
    shapes = synthesized_shapes(synth, case["exprs"])
    return metrics(case, neutral, shapes, comp.weights, time.perf_counter() - t), comp


def true_labels(case, set_size):
    w = case["weights"]
    top = np.argsort(-w, axis=1, kind="stable")[:, :set_size]
    return LabelSpace(case["chars"].n_characters, set_size).label_of(top)


def blended_offsets(case, weights):
    shapes = {}
    for e in case["exprs"]:
        names = list(e.offsets)
        idx = [case["chars"].index(c) for c in names]
        w = weights[:, idx] if weights.ndim == 2 else np.broadcast_to(weights[idx], (len(case["sculpt"]), len(idx)))
        w = w / np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
        shapes[e.name] = np.einsum("nk,knc->nc", w, np.stack([e.offsets[c] for c in names]))
        for ib in e.inbetweens:
            shapes[f"{e.name}/{ib.name}"] = np.einsum("nk,knc->nc", w, np.stack([ib.offsets[c] for c in names]))
    return shapes


def run_baselines(case, our_weights):
    chars, sculpt = case["chars"], case["sculpt"]
    out = {}
    t = time.perf_counter()
    k = bl.nearest_character(chars, sculpt)
    near = chars.names[k]
    out["nearest character"] = metrics(case, sculpt, character_shapes(case["exprs"], near), None, time.perf_counter() - t)

    t = time.perf_counter()
    gw = bl.global_weights(chars, sculpt)
    neutral = bl.global_blend_neutral(chars, sculpt, gw)
    out["global blend"] = metrics(case, neutral, blended_offsets(case, gw), np.broadcast_to(gw, our_weights.shape), time.perf_counter() - t)

    t = time.perf_counter()
    neutral = bl.position_blend_neutral(chars, sculpt, our_weights)
    out["position blend (our weights)"] = metrics(case, neutral, blended_offsets(case, our_weights), our_weights, time.perf_counter() - t)

    t = time.perf_counter()
    dt = bl.DeformationTransfer(chars.topology, chars.neutrals[k], sculpt)
    out["deformation transfer (nearest)"] = metrics(
        case, sculpt, character_shapes(case["exprs"], near, dt.transfer), None, time.perf_counter() - t
    )
    return out


# ----------------------------------------------------------------------------- skeletons
RIG_PARENTS = np.array([-1, 0, 0, 0])  # Head > Jaw, LeftEye, RightEye


def procedural_rig(layout, p):
    """The joint rule of the procedural faces: (4, 3) positions and (n, 4) skin, for
    proportions ``p`` ((6,) or (n, 6) per vertex, as the true new face's).

    Jaw: the jawOpen hinge (``procedural.expression_points``) averaged over the
    points it moves, weighted as it moves them; eyes: the eyeball centres; head:
    10% of the depth in front of the origin. Skin: the jaw weights the points
    jawOpen rotates by how much it rotates them, each eye its eyeball, the head the rest.
    """
    import procedural as pr

    p = pr._per_vertex(layout, p)
    n_face = len(layout.uv)
    u, v = layout.uv[:, 0], layout.uv[:, 1]
    height, depth = p[:n_face, 1], p[:n_face, 2]
    below = (v < layout.mouth_v - 1e-9) | layout.lower_lip
    fall = np.where(below, pr._bump(np.abs(u) / 0.95), 0.0)
    hinge = np.stack([np.zeros_like(height), 0.5 * height * pr.MOUTH_V + 0.05 * height, 0.2 * depth], axis=1)
    joints = [np.array([0.0, 0.0, 0.1 * depth.mean()]), (fall[:, None] * hinge).sum(axis=0) / fall.sum()]
    for side in (0, 1):
        idx = np.flatnonzero(layout.eyeball == side)
        joints.append(pr._eye_centres(p[idx], layout.eyeball[idx]).mean(axis=0))
    skin = np.zeros((layout.topology.n_points, 4))
    skin[:n_face, 0], skin[:n_face, 1] = 1 - fall, fall
    skin[layout.eyeball == 0, 2] = 1
    skin[layout.eyeball == 1, 3] = 1
    return np.stack(joints), skin


def joint_rows(case, comp, neutral):
    """Joint placement error (RMS over joints / diag): ours against moving the nearest or the mean skeleton."""
    from blendsynth.geometry.skeleton import place_joints

    chars, layout = case["chars"], case["layout"]
    rigs = [procedural_rig(layout, p) for p in case["params"]]
    binds = np.repeat(np.repeat(np.eye(4)[None, None], 4, axis=1), len(rigs), axis=0)
    for c, (pos, _) in enumerate(rigs):
        binds[c, :, 3, :3] = pos
    skins = np.stack([sk for _, sk in rigs])
    truth, _ = procedural_rig(layout, case["per_vertex"])
    truth = truth + (neutral.mean(axis=0) - case["true_neutral"].mean(axis=0))  # the sculpt stands elsewhere
    placed = place_joints(chars.neutrals, binds, RIG_PARENTS, skins, comp.weights, neutral)
    err = lambda pos: float(np.sqrt(((pos - truth) ** 2).sum(axis=1).mean()) / case["diag"])  # noqa: E731
    k = bl.nearest_character(chars, case["sculpt"])
    near = rigs[k][0] + (neutral.mean(axis=0) - chars.neutrals[k].mean(axis=0))
    mean = np.mean([pos for pos, _ in rigs], axis=0) + (neutral.mean(axis=0) - chars.neutrals.mean(axis=(0, 1)))
    return {"blendsynth": err(placed.bind[:, 3, :3]), "nearest skeleton moved": err(near), "mean skeleton moved": err(mean)}


# ----------------------------------------------------------------------------- rough sculpts
#: Sculpt roughness: smooth deviations from the true face of these RMS amplitudes
#: (fractions of the diagonal) at these wavelengths (whole head .. one feature).
AMPLITUDES = (0.005, 0.01, 0.02)
WAVELENGTHS = (1.0, 0.5, 0.25)
#: keep_sculpt_above values compared (inf = the paper's pure integration)
KEEPS = (np.inf, 1.0, 0.5, 0.3, 0.2)


def rough_sculpt(case, amplitude, wavelength, seed=0):
    """The true neutral plus a sum of plane waves of one wavelength, RMS ``amplitude`` x diag, plus an offset."""
    t = case["true_neutral"]
    return t + rough_bumps(t, amplitude, wavelength, seed) + SCULPT_OFFSET


def rough_sculpts(case, amplitudes=AMPLITUDES):
    """{row label: sculpt} at every roughness, each row with its own fixed seed (every script reads the same sculpts)."""
    return {f"amp {a * 100:g}% wl {w:g}": rough_sculpt(case, a, w, seed=int(a * 1000 + w * 10)) for a in amplitudes for w in WAVELENGTHS}


def locality(chars, weights, result, sculpt):
    """RMS of the result's edge vectors minus the blend of the training edges under
    the result's own weights, over the same for the sculpt (the sculpt scores 1)."""
    topo = chars.topology
    d = topo.incidence
    e = topo.edges
    we = 0.5 * (weights[e[:, 0]] + weights[e[:, 1]])
    blend = np.einsum("ek,kec->ec", we, np.stack([d @ c for c in chars.neutrals]))
    rms = lambda x: np.sqrt((x**2).sum(axis=1).mean())  # noqa: E731
    return float(rms(d @ result - blend) / max(rms(d @ sculpt - blend), 1e-300))


def edge_deviation_over_spread(case):
    """RMS of the sculpt's edge vectors minus the true face's, over the RMS spread of the training
    characters' edges about their mean: above 1, the sculpt's local shape is further from the truth
    than the characters are from each other, and no local-shape fit can tell them apart."""
    d = case["chars"].topology.incidence
    rms = lambda x: float(np.sqrt((x**2).sum(axis=-1).mean()))  # noqa: E731
    edges = np.stack([d @ c for c in case["chars"].neutrals])
    return rms(d @ case["sculpt"] - d @ case["true_neutral"]) / rms(edges - edges.mean(axis=0))


def truth_diagnostics(case, defaults):
    """Is the truth this model's optimum? The labelling energy of the true sets (their weights
    fitted) over that of the labelling found, and the true sets' expressions: above 1, a better
    solver would not find the truth, the energy prefers another labelling. And the share of
    pure-region vertices whose whole region's positions (the sculpt's offset removed) are
    nearest the true character: what a choice made per region, not per sample, could read."""
    found = compose(case["chars"], case["sculpt"], defaults)
    m, imposed = run_blendsynth(case, defaults, vertex_labels=true_labels(case, defaults.set_size))
    dominant = case["weights"].argmax(axis=1)
    inside = interior(case["chars"].topology, case["pure"], dominant)
    x = np.stack(case["chars"].neutrals)
    s = case["sculpt"] - SCULPT_OFFSET
    right = 0
    for k in np.unique(dominant[inside]):
        region = inside & (dominant == k)
        rms = np.sqrt(((x[:, region] - s[region]) ** 2).sum(axis=-1).mean(axis=-1))
        right += region.sum() * (rms.argmin() == k)
    return dict(
        energy_true_over_found=imposed.report.bp_energy / found.report.bp_energy,
        true_labels=dict(expressions=m["expressions"], inbetweens=m["inbetweens"], weights_l1=m["weights_l1"]),
        region_nearest_accuracy=float(right / max(inside.sum(), 1)),
    )


def rough_rows(case, defaults):
    """Every roughness of the sculpt: neutral (per keep size), locality, expressions, dominant accuracy."""
    rows = {}
    comp_variants = {
        "defaults": defaults,
        "set_size=2": replace(defaults, set_size=2),
        "confidence=0": replace(defaults, confidence=0.0),
        "transition_cost=inf": replace(defaults, transition_cost=np.inf),
        "compare_positions_above=inf": replace(defaults, compare_positions_above=np.inf),
        "compare_positions_above=2": replace(defaults, compare_positions_above=2.0),
        "compare_positions_above=0.5": replace(defaults, compare_positions_above=0.5),
    }
    for label, sculpt in rough_sculpts(case).items():
        c = dict(case, sculpt=sculpt)
        row = {"edge_deviation_over_spread": edge_deviation_over_spread(c)}
        gw = bl.global_weights(c["chars"], c["sculpt"])
        g_neutral = bl.global_blend_neutral(c["chars"], c["sculpt"], gw)
        row["global_blend"] = metrics(c, g_neutral, blended_offsets(c, gw))
        near = c["chars"].names[bl.nearest_character(c["chars"], c["sculpt"])]
        row["nearest"] = metrics(c, c["sculpt"], character_shapes(c["exprs"], near))
        k = c["chars"].index(near)
        dt = bl.DeformationTransfer(c["chars"].topology, c["chars"].neutrals[k], c["sculpt"])
        row["deformation transfer"] = metrics(c, c["sculpt"], character_shapes(c["exprs"], near, dt.transfer))
        for vname, opts in comp_variants.items():
            comp = compose(c["chars"], c["sculpt"], opts)
            keeps = KEEPS if vname == "defaults" else (opts.keep_sculpt_above,)
            for keep in keeps:
                o = replace(opts, keep_sculpt_above=keep)
                synth = Synthesizer(c["chars"], comp, c["sculpt"], o)
                neutral = synth.neutral()
                if keep == keeps[0]:
                    shapes = synthesized_shapes(synth, c["exprs"])
                r = metrics(c, neutral, shapes, comp.weights)
                r["locality"] = locality(c["chars"], comp.weights, neutral, c["sculpt"])
                r["neutral_vs_global"] = r["neutral"] / row["global_blend"]["neutral"]
                row[f"{vname} keep={keep:g}" if vname == "defaults" else vname] = r
            if vname == "defaults":  # the neutral with its transitions (the same composition)
                o = replace(opts, neutral_transitions=True)
                neutral = Synthesizer(c["chars"], comp, c["sculpt"], o).neutral()
                r = metrics(c, neutral, shapes, comp.weights)
                r["locality"] = locality(c["chars"], comp.weights, neutral, c["sculpt"])
                r["neutral_vs_global"] = r["neutral"] / row["global_blend"]["neutral"]
                row["neutral_transitions"] = r
        if c["weights"] is not None:
            row["truth"] = truth_diagnostics(c, defaults)
        rows[label] = row
    return rows


def global_mix_rows(case, defaults, seed=1):
    """Sculpts that are one global blend of 2, 3 and all the characters (0.4% noise): where the
    frame of the position term is hardest to find (a blend of many lies near no segment
    between two), against the composition without the term."""
    from blendsynth.geometry.frame import frame_shift

    layout, params, chars = case["layout"], case["params"], case["chars"]
    rng = np.random.default_rng(seed)
    n, k = chars.topology.n_points, chars.n_characters
    two = np.zeros(k)
    two[[2, 5]] = 0.5
    three = np.zeros(k)
    three[[1, 3, 6]] = rng.dirichlet(np.ones(3))
    rows = {}
    for label, mix in (("50/50 of two", two), ("three", three), (f"all {k}", rng.dirichlet(np.ones(k)))):
        w = np.broadcast_to(mix, (n, k)).copy()
        true_neutral, truth, diag = true_face(layout, w @ params)
        sculpt = true_neutral + smooth_noise(true_neutral, 0.004 * diag, 0) + SCULPT_OFFSET
        c = dict(case, sculpt=sculpt, true_neutral=true_neutral, truth=truth, weights=w, pure=np.zeros(n, bool), diag=diag)
        best = SCULPT_OFFSET + (sculpt - true_neutral - SCULPT_OFFSET).mean(axis=0)
        row = {"frame_error_segments": float(np.linalg.norm(frame_shift(sculpt, chars.neutrals) - best) / diag)}
        for vname, opts in (("defaults", defaults), ("compare_positions_above=inf", replace(defaults, compare_positions_above=np.inf))):
            row[vname], comp = run_blendsynth(c, opts)
            if comp.frame_shift is not None:
                row["frame_error"] = float(np.linalg.norm(comp.frame_shift - best) / diag)
        rows[label] = row
    return rows


def print_rough(cname, rows, defaults):
    keep_d = defaults.keep_sculpt_above
    print(
        f"\n== {cname}, rough sculpts: neutral error / global blend's (locality ratio) per keep_sculpt_above; "
        f"expressions (inbetween) vs the best baseline; dominant accuracy (defaults / set 2 / confidence 0 / transitions off / "
        f"positions off); expressions (inbetween) with transitions off, with positions off (the previous defaults); "
        f"sculpt edge deviation / the characters' spread; with --neutral-transitions: neutral / global blend's (locality)"
    )
    head = " ".join(f"{'keep=' + format(k, 'g'):>14s}" for k in KEEPS)
    print(
        f"{'sculpt':18s} {head} {'expr (inb)':>16s} {'best bl':>15s} {'ratio':>5s} {'dominant':>29s} {'tr. off':>16s} "
        f"{'pos. off':>16s} {'dev/spr':>7s} {'neutral tr.':>13s}"
    )
    for label, row in rows.items():
        cells = " ".join(
            f"{row[f'defaults keep={k:g}']['neutral_vs_global']:6.2f} ({row[f'defaults keep={k:g}']['locality']:4.2f})" for k in KEEPS
        )
        d = row[f"defaults keep={keep_d:g}"]
        best = min(row[b]["expressions"] for b in ("global_blend", "nearest", "deformation transfer"))
        best_ib = min(row[b]["inbetweens"] or 0.0 for b in ("global_blend", "nearest", "deformation transfer"))
        dom = "/".join(
            "-" if row[v].get("dominant_accuracy") is None else f"{row[v]['dominant_accuracy'] * 100:.1f}"
            for v in (f"defaults keep={keep_d:g}", "set_size=2", "confidence=0", "transition_cost=inf", "compare_positions_above=inf")
        )
        ratio = f"{d['expressions'] / best:5.2f}" if best > 1e-9 else "    -"
        pair = lambda r: f"{r['expressions']:7.4f} ({r['inbetweens'] or 0.0:6.4f})"  # noqa: E731
        print(
            f"{label:18s} {cells} {pair(d)} {best:7.4f} ({best_ib:5.4f}) {ratio} {dom:>29s} "
            f"{pair(row['transition_cost=inf'])} {pair(row['compare_positions_above=inf'])} {row['edge_deviation_over_spread']:7.2f} "
            f"{row['neutral_transitions']['neutral_vs_global']:6.2f} ({row['neutral_transitions']['locality']:4.2f})"
        )
    if all("truth" in row for row in rows.values()):
        print(
            f"{'':18s} is the truth the model's optimum? energy of the true sets / of the labelling found; their expressions "
            f"(inbetween) and weights L1; accuracy of the character nearest each whole pure region's positions"
        )
        for label, row in rows.items():
            t = row["truth"]
            print(
                f"{label:18s} {t['energy_true_over_found']:6.3f}  {t['true_labels']['expressions']:.4f} "
                f"({t['true_labels']['inbetweens'] or 0.0:.4f})  L1 {t['true_labels']['weights_l1']:.3f}  "
                f"{100 * t['region_nearest_accuracy']:5.1f}%"
            )
    print(f"{'':18s} dominant accuracy per --compare-positions-above (inf / 2 / 1 default / 0.5) and expressions:")
    for label, row in rows.items():
        vs = ("compare_positions_above=inf", "compare_positions_above=2", f"defaults keep={keep_d:g}", "compare_positions_above=0.5")
        print(
            f"{label:18s} "
            + "  ".join(
                ("    -" if row[v].get("dominant_accuracy") is None else f"{row[v]['dominant_accuracy'] * 100:5.1f}")
                + f" {row[v]['expressions']:.4f}"
                for v in vs
            )
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="blendsynth quality benchmark")
    ap.add_argument(
        "--json",
        metavar="PATH",
        help="also write the results as JSON to PATH (default: print only; the committed bench/results/quality.json "
        "is the full run's, so --quick or --no-rough may not write it)",
    )
    ap.add_argument(
        "--ict", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "ict_face_light", "ict_face_region.npz")
    )
    ap.add_argument("--quick", action="store_true", help="defaults and baselines only (no variant sweep)")
    ap.add_argument("--no-rough", action="store_true", help="skip the rough-sculpt table")
    args = ap.parse_args(argv)
    if args.json and (args.quick or args.no_rough) and os.path.realpath(args.json) == os.path.realpath(COMMITTED):
        ap.error(f"{args.json} is the committed record of a full run: write a partial run (--quick, --no-rough) elsewhere")
    defaults = SynthOptions()
    variants = {
        "blendsynth (defaults)": defaults,
    }
    if not args.quick:
        variants.update(
            {
                "descriptor=uniform": replace(defaults, descriptor="uniform"),
                "descriptor=cotangent": replace(defaults, descriptor="cotangent"),
                "descriptor=edges+cotangent": replace(defaults, descriptor="edges+cotangent"),
                "transfer=direct": replace(defaults, transfer="direct"),
                "transfer=edges (paper)": replace(defaults, transfer="edges"),
                "screen=0.03": replace(defaults, screen=0.03),
                "screen=0.3": replace(defaults, screen=0.3),
                "screen=1": replace(defaults, screen=1.0),
                "alpha=0.0005": replace(defaults, alpha=0.0005),
                "alpha=0.01": replace(defaults, alpha=0.01),
                "set_size=2": replace(defaults, set_size=2),
                "samples=1000": replace(defaults, samples=1000),
                "confidence=0 (every sample's own fit)": replace(defaults, confidence=0.0),
                "confidence=4": replace(defaults, confidence=4.0),
                "confidence=8": replace(defaults, confidence=8.0),
                "keep_sculpt_above=inf (the paper's integration)": replace(defaults, keep_sculpt_above=np.inf),
                "compare_positions_above=inf (local shape only, the paper)": replace(defaults, compare_positions_above=np.inf),
                "compare_positions_above=2": replace(defaults, compare_positions_above=2.0),
                "compare_positions_above=0.5": replace(defaults, compare_positions_above=0.5),
                "transition_cost=inf (the paper's constant mix)": replace(defaults, transition_cost=np.inf),
                "transition_cost=0.3": replace(defaults, transition_cost=0.3),
                "transition_cost=3": replace(defaults, transition_cost=3.0),
                "neutral_transitions": replace(defaults, neutral_transitions=True),
                "keep_sculpt_above=0.2": replace(defaults, keep_sculpt_above=0.2),
                "alpha=0, no resampling": replace(defaults, alpha=0.0, samples=10**9, confidence=0.0),
                "alpha=0, no resampling, confidence=2": replace(defaults, alpha=0.0, samples=10**9),
            }
        )
    results = {}
    cases = {"patchwork": lambda: procedural_case("patchwork"), "mixed": lambda: procedural_case("mixed")}
    if os.path.exists(args.ict):
        cases["ict"] = lambda: ict_case(args.ict)
    for cname, make in cases.items():
        case = make()
        rows = {}
        for vname, opts in variants.items():
            rows[vname], comp = run_blendsynth(case, opts)
            if vname == "blendsynth (defaults)":
                ours = comp.weights
        if case["weights"] is not None:
            rows["true-label bound"], _ = run_blendsynth(case, defaults, vertex_labels=true_labels(case, defaults.set_size))
            for label, opts in (("", defaults), (", transition_cost=inf", replace(defaults, transition_cost=np.inf))):
                comp = compose(case["chars"], case["sculpt"], opts)
                neutral = Synthesizer(case["chars"], comp, case["sculpt"], opts).neutral()
                results[f"{cname} (joints{label})"] = joints = joint_rows(case, comp, neutral)
                print(
                    f"\n== {cname}, joint placement{label} (RMS error / diagonal): " + ", ".join(f"{m} {e:.4f}" for m, e in joints.items())
                )
        if cname == "patchwork":
            results["global mixes"] = mixes = global_mix_rows(case, defaults)
            print(
                "\n== global mixes (the sculpt one blend of characters everywhere): frame error / diagonal (the segments' start, "
                "the composition's); weights L1, expressions, inbetween with the defaults and with --compare-positions-above inf"
            )
            for label, row in mixes.items():
                print(
                    f"{label:14s} frame {row['frame_error_segments'] * 100:.2f}% -> {row['frame_error'] * 100:.2f}%  "
                    + "  |  ".join(
                        f"{v}: {row[v]['weights_l1']:.3f} {row[v]['expressions']:.4f} {row[v]['inbetweens']:.4f}"
                        for v in ("defaults", "compare_positions_above=inf")
                    )
                )
        if case["weights"] is not None:  # the locality measure on the truth itself (a blend of positions)
            results[f"{cname} (locality of the true face)"] = truth_loc = locality(
                case["chars"], case["weights"], case["true_neutral"], case["sculpt"]
            )
            print(f"\n== {cname}: locality of the true face under the true weights {truth_loc:.2f}")
        rows.update(run_baselines(case, ours))
        results[cname] = rows
        if not args.no_rough:
            results[f"{cname} (rough sculpts)"] = rough = rough_rows(case, defaults)
            print_rough(cname, rough, defaults)
        print(
            f"\n== {cname}: {case['chars'].topology.n_points} vertices, {case['chars'].n_characters} characters, "
            f"{len(case['truth'])} shapes (incl. inbetweens)"
        )
        print(f"{'method':40s} {'neutral':>9s} {'expr':>8s} {'inbetw':>8s} {'W L1':>7s} {'dom.acc':>7s} {'leak':>8s} {'s':>6s}")
        for m, r in rows.items():
            f = lambda x, p=4: "-" if x is None else f"{x:.{p}f}"  # noqa: E731
            print(
                f"{m:40s} {r['neutral']:9.2e} {r['expressions']:8.2e} {f(r['inbetweens']):>8s} "
                f"{f(r.get('weights_l1'), 3):>7s} {f(r.get('dominant_accuracy'), 3):>7s} {r['static_leak']:8.1e} {r['seconds']:6.2f}"
            )
    if not args.json:
        return 0
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w") as fjs:
        json.dump({"date": time.strftime("%Y-%m-%d"), "results": results}, fjs, indent=1)
    print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
