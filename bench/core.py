"""Speed and memory of the numerical core (issue: composition and synthesis core).

W1: ~25,000-vertex face-like mesh, 10 characters, 50 expressions, n_k = 3.
W2: ~100,000 vertices, 20 characters, 200 expressions (1,140 candidate sets).

Each workload runs in its own process so its peak RSS is its own. Expressions
are generated on the fly, one at a time, and dropped after synthesis, as a
streaming caller would; as ``SparseOffsets`` of the points they move, as the
USD reader gives a BlendShape with pointIndices (and once more as dense
arrays on one thread, for comparison). Prints per-stage seconds, peak memory and the ratio of
synthesis time to its floor (one factorization plus the solves it needs, on
one thread, timed in the same run). The synthesis runs with the default
thread count (blendsynth.threads: one below 20,000 points) and again on one
thread, so the threads' gain is measured in the same run; with threads the
input generator overlaps the workers, as a job's USD reading does.

    python bench/core.py            # W1 and W2
    python bench/core.py W1         # one of them
"""

from __future__ import annotations

import _fixtures  # noqa: F401  (tests/procedural.py on the path)
import json
import resource
import subprocess
import sys
import time

import numpy as np

WORKLOADS = {
    "W1": dict(grid=158, characters=10, expressions=50),
    "W2": dict(grid=316, characters=20, expressions=200),
}


def _expressions(layout, chars, params, count, seed=7, sparse=False):
    """Random compact bumps whose size and direction depend on each character.

    sparse: offsets as ``SparseOffsets`` of the bump's points, as the USD
    reader gives a BlendShape with pointIndices (else dense (n, 3) arrays).
    """
    from blendsynth import Expression, SparseOffsets
    from procedural import _bump

    rng = np.random.default_rng(seed)
    n_face = layout.uv.shape[0]
    u, v = layout.uv[:, 0], layout.uv[:, 1]
    for e in range(count):
        cu, cv = rng.uniform(-0.8, 0.8, 2)
        radius = rng.uniform(0.15, 0.4)
        direction = rng.normal(size=3)
        f = _bump(np.hypot(u - cu, v - cv) / radius)
        support = np.flatnonzero(f)
        offsets = {}
        for name, p in zip(chars.names, params):
            if sparse:
                offsets[name] = SparseOffsets(chars.topology.n_points, support, f[support, None] * direction * (0.05 * p[0]))
                continue
            d = np.zeros((chars.topology.n_points, 3))
            d[:n_face] = f[:, None] * direction * (0.05 * p[0])
            offsets[name] = d
        yield Expression(f"shape{e:03d}", offsets)


def run(name: str) -> dict:
    from blendsynth import SynthOptions, Synthesizer, compose
    from blendsynth.geometry.integrate import Integrator
    from procedural import character_family, face_layout, random_params

    cfg = WORKLOADS[name]
    t0 = time.perf_counter()
    layout = face_layout(cfg["grid"], cfg["grid"], eyeballs=True, sphere_res=16)
    params = random_params(cfg["characters"], seed=3)
    chars, _ = character_family(layout, params)
    rng = np.random.default_rng(5)
    mix = rng.dirichlet(np.ones(cfg["characters"]), size=1)[0]
    target = np.einsum("k,knc->nc", mix, chars.neutrals) + 0.01 * rng.normal(size=chars.neutrals.shape[1:])
    setup = time.perf_counter() - t0

    opts = SynthOptions(set_size=3)
    t = time.perf_counter()
    comp = compose(chars, target, opts)
    t_compose = time.perf_counter() - t

    t = time.perf_counter()
    synth = Synthesizer(chars, comp, target, opts)
    neutral = synth.neutral()
    count = 0
    for shape in synth.expressions(_expressions(layout, chars, params, cfg["expressions"], sparse=True)):
        count += 1
        del shape
    t_synth = time.perf_counter() - t

    # the same shapes on one thread (with threads the input generator, on the calling
    # thread, overlaps the workers' synthesis, as a job's USD reading does)
    t = time.perf_counter()
    one = Synthesizer(chars, comp, target, opts, threads=1, cache=synth._integrators)
    for shape in one.expressions(_expressions(layout, chars, params, cfg["expressions"], sparse=True)):
        del shape
    t_synth_one = time.perf_counter() - t

    # the same shapes given as dense (n, 3) arrays, on one thread (as before SparseOffsets)
    t = time.perf_counter()
    for shape in one.expressions(_expressions(layout, chars, params, cfg["expressions"])):
        del shape
    t_synth_dense = time.perf_counter() - t

    # floor: one factorization per system used + one (n, 3) solve per shape
    topo = chars.topology
    t = time.perf_counter()
    anchored = Integrator(topo, 0.0)
    screened = Integrator(topo, opts.screen)
    rhs = np.random.default_rng(0).normal(size=(topo.n_edges, 3))
    anchored.solve(rhs, means=np.zeros((topo.n_components, 3)))
    for _ in range(count):
        screened.solve(rhs, guide=np.zeros((topo.n_points, 3)))
    t_floor = time.perf_counter() - t

    # time to generate the expressions alone (not ours: subtract from synthesis)
    t = time.perf_counter()
    for _ in _expressions(layout, chars, params, cfg["expressions"], sparse=True):
        pass
    t_gen = time.perf_counter() - t
    t = time.perf_counter()
    for _ in _expressions(layout, chars, params, cfg["expressions"]):
        pass
    t_gen_dense = time.perf_counter() - t

    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    r = comp.report
    return {
        "workload": name,
        "vertices": topo.n_points,
        "components": topo.n_components,
        "characters": chars.n_characters,
        "expressions": count,
        "labels": r.n_labels,
        "samples": r.n_samples,
        "bp_iterations": r.bp_iterations,
        "bp_converged": r.bp_converged,
        "bp_stop_reason": r.bp_stop_reason,
        "setup_s": setup,
        "compose_s": t_compose,
        "compose_stages_s": r.timings,
        "synthesis_s": t_synth - t_gen,
        "synthesis_one_thread_s": t_synth_one - t_gen,
        "synthesis_dense_one_thread_s": t_synth_dense - t_gen_dense,
        "threads": synth.threads,
        "expression_generation_s": t_gen,
        "synthesis_floor_s": t_floor,
        "synthesis_over_floor": (t_synth - t_gen) / t_floor,
        "peak_rss_mb": peak_mb,
        "neutral_finite": bool(np.isfinite(neutral).all()),
    }


def main(argv: list[str]) -> int:
    if len(argv) == 2 and argv[0] == "--child":
        print(json.dumps(run(argv[1])))
        return 0
    names = argv or list(WORKLOADS)
    for name in names:
        out = subprocess.run([sys.executable, __file__, "--child", name], capture_output=True, text=True)
        if out.returncode:
            print(out.stderr, file=sys.stderr)
            return 1
        res = json.loads(out.stdout.strip().splitlines()[-1])
        stages = ", ".join(f"{k} {v:.3f}" for k, v in res["compose_stages_s"].items())
        print(
            f"{name}: {res['vertices']} vertices ({res['components']} components), {res['characters']} characters, "
            f"{res['expressions']} expressions, {res['labels']} labels on {res['samples']} samples\n"
            f"  compose    {res['compose_s']:.3f} s  ({stages}; BP {res['bp_iterations']} it, {res['bp_stop_reason']})\n"
            f"  synthesis  {res['synthesis_s']:.3f} s  (floor {res['synthesis_floor_s']:.3f} s, ratio {res['synthesis_over_floor']:.2f}x; "
            f"input generation {res['expression_generation_s']:.3f} s excluded; {res['threads']} threads, "
            f"on one thread {res['synthesis_one_thread_s']:.3f} s; dense input, one thread {res['synthesis_dense_one_thread_s']:.3f} s)\n"
            f"  total      {res['compose_s'] + res['synthesis_s']:.3f} s, peak RSS {res['peak_rss_mb']:.0f} MB"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
