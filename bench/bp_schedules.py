"""Belief propagation schedules side by side on the quality benchmark's cases.

    python bench/bp_schedules.py

For each case (patchwork, mixed, ICT; the near-exact sculpt and the rough
sculpts of bench/quality.py) and for alpha x 1/3, 1, 3: the labelling energy,
iterations, message updates (in units of one full sweep, 2 x edges) and
seconds of the synchronous damped schedule (0.1's) and the sequential one
(the default). The issue's bar: energy no worse, far fewer iterations.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import replace

HERE = os.path.dirname(os.path.abspath(__file__))
from quality import AMPLITUDES, ict_case, procedural_case, rough_sculpts  # noqa: E402

from blendsynth import SynthOptions, compose  # noqa: E402


def main() -> int:
    base = SynthOptions()
    ict = os.path.join(HERE, "..", "..", "shared", "data", "ict_face_light", "ict_face_region.npz")
    cases = {"patchwork": lambda: procedural_case("patchwork"), "mixed": lambda: procedural_case("mixed")}
    if os.path.exists(ict):
        cases["ict"] = lambda: ict_case(ict)
    print(f"BP schedules, {time.strftime('%Y-%m-%d')}: energy (iterations, sweeps of messages, seconds)")
    print(f"{'case':28s} {'alpha':>8s} {'synchronous':>34s} {'sequential':>34s} {'dE':>8s}")
    worst, its = 0.0, [[], []]
    for cname, make in cases.items():
        case = make()
        sculpts = {"near-exact": case["sculpt"]}
        sculpts.update(rough_sculpts(case, AMPLITUDES[-1:]))
        for sname, sculpt in sculpts.items():
            for f in (1 / 3, 1.0, 3.0):
                cells = []
                for i, schedule in enumerate(("synchronous", "sequential")):
                    r = compose(case["chars"], sculpt, replace(base, alpha=base.alpha * f, bp_schedule=schedule)).report
                    cells.append((r.bp_energy, r.bp_iterations, r.bp_message_updates, r.timings["belief_propagation"]))
                    its[i].append(r.bp_iterations)
                full = cells[0][2] / max(cells[0][1], 1)  # one synchronous iteration = every message once
                txt = [f"{e:12.6g} ({n:2d} it, {u / full:5.1f} sw, {t:5.2f} s)" for e, n, u, t in cells]
                d = (cells[1][0] - cells[0][0]) / abs(cells[0][0])
                worst = max(worst, d)
                print(f"{cname + ' ' + sname:28s} {base.alpha * f:8.2g} {txt[0]:>34s} {txt[1]:>34s} {d * 100:7.3f}%")
    print(
        f"iterations: synchronous mean {sum(its[0]) / len(its[0]):.1f}, sequential mean {sum(its[1]) / len(its[1]):.1f}; "
        f"worst relative energy change {worst * 100:+.3f}%"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
