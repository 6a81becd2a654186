"""A warm session on W1 (issue 12): local edits, new sculpts, the whole asset, against cold runs.

    python bench/session.py [--repeats 3]

W1 stages as bench/e2e.py builds them (25k vertices, 10 characters, 50
expressions, .usdc). Measured in one process, best of N:
- building the session (reading every training character once);
- a local edit of the sculpt (a bump on the nose, ~5% of the face): composition
  + neutral, warm;
- an arbitrary new sculpt (another blend of the characters plus noise): warm;
- the full asset with 50 expressions written by ``session.write``;
- the same sculpts composed cold (``compose``): labels equal, weight and
  neutral differences (over the diagonal), energies.
Targets: local edit <= 0.1 s, new sculpt <= 0.3 s, asset <= 1 s, results as cold.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
from core import WORKLOADS  # noqa: E402
from e2e import build  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    from blendsynth import Session, Synthesizer, compose

    with tempfile.TemporaryDirectory() as folder:
        target, training = build(folder, WORKLOADS["W1"])
        t = time.perf_counter()
        session = Session(target, training)
        t_build = time.perf_counter() - t
        first = session.solve()
        base = first.sculpt
        diag = float(np.linalg.norm(np.ptp(base, axis=0)))
        # a local edit: the nose (the face's frontmost region) pushed out by 2% of the diagonal
        front = base[:, 2] > np.quantile(base[:, 2], 0.95)
        centre = base[front].mean(axis=0)
        r = np.linalg.norm(base - centre, axis=1) / (0.1 * diag)
        local = base + (0.02 * diag * np.clip(1 - r**2, 0, None) ** 2)[:, None] * np.array([0.0, 0.0, 1.0])
        rng = np.random.default_rng(11)
        chars = session.characters
        other = np.einsum("k,knc->nc", rng.dirichlet(np.ones(chars.n_characters)), chars.neutrals)
        other += 0.01 * rng.normal(size=other.shape)
        rows = []
        for label, sculpt in (("local edit", local), ("new sculpt", other)):
            times, res = [], None
            for _ in range(args.repeats):
                session.solve(base)
                run = session.solve(sculpt)
                times.append(run.seconds)
                if res is None or run.seconds < res.seconds:  # its stages are printed with the best time
                    res = run
            cold = compose(chars, sculpt, session.options)
            cold_neutral = Synthesizer(chars, cold, sculpt, session.options).neutral()
            rows.append((label, min(times), res, cold, float(np.abs(res.neutral - cold_neutral).max() / diag)))
        writes = []
        for i in range(args.repeats):
            t = time.perf_counter()
            session.write(os.path.join(folder, f"New{i}.usdc"))
            writes.append(time.perf_counter() - t)

    print(
        f"session on W1 ({chars.topology.n_points} vertices, {chars.n_characters} characters, "
        f"{len(session.inputs.expression_names)} expressions), {time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores"
    )
    print(f"  build (read the training set once): {t_build:.2f} s; first solve {first.seconds:.2f} s")
    for label, best, res, cold, dn in rows:
        tm = res.timings
        print(
            f"  {label:10s}: {best:.3f} s (compose {tm['compose']:.3f}, neutral {tm['neutral']:.3f}; unary re-solved on "
            f"{res.composition.report.n_unary_solved} of {res.composition.report.n_samples} samples, "
            f"{res.composition.report.bp_message_updates} message updates)"
        )
        print(f"  {'':10s}  compose stages: " + ", ".join(f"{k} {v:.3f}" for k, v in res.composition.report.timings.items()))
        same = np.array_equal(res.composition.labels, cold.labels)
        print(
            f"  {'':10s}  vs cold: labels {'equal' if same else f'differ on {(res.composition.labels != cold.labels).mean() * 100:.2f}% of vertices'}, "
            f"weights max diff {np.abs(res.composition.weights - cold.weights).max():.1e}, neutral max diff {dn:.1e} x diag, "
            f"energy {res.composition.report.bp_energy:.6g} vs {cold.report.bp_energy:.6g}"
        )
    print(f"  asset with every expression written: {min(writes):.2f} s (best of {args.repeats})")
    print("  targets: local edit <= 0.1 s, new sculpt <= 0.3 s, asset <= 1 s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
