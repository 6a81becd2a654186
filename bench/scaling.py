"""Studio libraries: how a `blendsynth synth` job grows with characters, points and expressions (issue 25),
and whether its plan's estimates hold (issue 37).

    python bench/scaling.py [--quick] [--only K|'K featured'|'K ict'|'K anny'|points|expressions|search|masks|textures|studio]

Every job is the real command in a subprocess on procedural faces written as
.usdc stages (as bench/e2e.py writes them): wall time, the child's peak
memory (ru_maxrss), the report's per-stage split, the memory estimate the
job was admitted with (and its ratio to the peak), the time estimate `--plan` gives
(its ratio to the wall, est/wall), and log-log growth slopes
between consecutive rows. The I/O floor of each job is measured in the same
run: a process that only opens every stage and reads every neutral and shape
(what any tool must do), and its own peak memory.

Grids: K 10/20/50/100/200 characters at ~12k points, 6 expressions, on four libraries
(issue 39), each printed with the labelling's share of compose, the pruned search's shared
pool's share, its rounds, sets and fits, and the growth slopes over K:

- ``faces``: ``tests/procedural.py``'s family (6 proportions within 15-60% of one base);
- ``featured``: proportions drawn wider (``wide_params``: e^(+-0.4-1.2), several kinds of head)
  and each character's own local features (``local_features``: 12 bumps in and out of its
  face). What makes the pool grow is the labelling's boundaries: the pool holds every set
  between two neighbours' different sets. Today's faces differ by 6 global proportions, so a
  few sets explain the whole sculpt (100-220 pool sets); wider proportions alone do not change
  that (70-110 sets at K = 20-50), local features do (210 sets at K = 20, 460 at K = 50:
  a region is best fitted by one character, the next by another);
- ``ict``: identities of the ICT face model (its 100 PCA identity modes with N(0, 1)
  coefficients; ../shared/data/ict_face_light, 9,409 points, its first 6 expression deltas,
  scaled per character): real identity variation, high-dimensional and local, the hardest
  (1,900 pool sets over 48 characters at K = 50 before issue 39);
- ``anny``: MakeHuman heads (bench/_anny.py: anny's CC0 base mesh and targets, its wheel
  downloaded once into bench/.cache): each head its own weights of 200-odd sculpting modifiers
  of the head, nose, mouth, eyes, ears, chin, cheeks, forehead, eyebrows and neck, as a studio's
  heads made from one template differ; MakeHuman's expression units; 15k points.

All four share one frame (centred on one origin): the position and transition terms are on.
Then points
10k-200k at 10 characters; expressions 50-500 sparse (bumps) and dense (the
whole face moves) at 12k points and 10 characters; the label search beyond
what ``auto`` picks (the exhaustive search at K = 20/40/60, ``--set-size 1`` at
K = 120, set sizes 4 and 5); region masks (grey PNG up to 8192^2, 8-channel
float and 16-channel half EXR); skin textures (3 maps of 1024^2-4096^2 on 5 or 8
characters, and 4096^2 maps composed at --texture-resolution 1024); and the studio job: 60k points, 40 characters, 400 sparse
expressions each with an inbetween (on the faces and on the featured library). Last, the estimates' ratios over every job
run, and the jobs outside the plan's bounds (memory within 1.5x of the peak,
time within 2x of the wall).
``--quick`` runs K = 10 and 24 (the pruned search, its pool) of each library only (a check that the script works, under a
minute; with ``--only``, that grid's smaller rows). Every job's stages are generated with fixed
seeds and kept in bench/.cache (never committed; ``--no-cache`` builds them afresh): a second run
times the same inputs without building them again.

Re-fitting the plan's pool model (``compose/labelling/cost.py``): the K grids print, per job, the
pool the plan expected (sets, seconds) beside the measured one, and the model's seconds for the
counts measured (``counts/pool``: 1.0 when the per-count constants hold); the last lines fit the
expected pool's law and the constants' factor to every K row run.
"""

from __future__ import annotations

import _fixtures  # noqa: F401  (tests/procedural.py on the path)
import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
from e2e import write_stage  # noqa: E402

LIBRARY_TITLES = {
    "faces": "~12k points (procedural faces)",
    "featured": "~12k points (featured: wider proportions, local features)",
    "ict": "9.4k points (ICT identities)",
    "anny": "15k points (MakeHuman heads, anny)",
}

#: grid side -> points (face grid plus two eyeballs)
GRIDS = {"10k": 98, "12k": 110, "25k": 158, "50k": 224, "100k": 316, "200k": 447, "60k": 245}


#: The libraries the K grid runs (see the module's docstring for why these).
LIBRARIES = ("faces", "featured", "ict", "anny")
ICT = os.path.join(HERE, "..", "..", "shared", "data", "ict_face_light", "ict_face_region.npz")


def ict_library(characters, expressions, seed=3):
    """(CharacterSet, (K, E, n, 3) offsets) of ICT identities: the face region's neutral plus
    N(0, 1) coefficients of its 100 identity modes; each one's expressions are the model's first
    ``expressions`` deltas, each scaled by the character's own factor (ICT's are generic)."""
    from blendsynth.geometry.topology import Topology
    from blendsynth.model import CharacterSet

    d = np.load(ICT)
    faces = d["faces"]
    topo = Topology.from_faces(np.full(len(faces), 4), faces.ravel(), len(d["neutral"]))
    rng = np.random.default_rng(seed)
    modes = d["identity_modes"].astype(np.float64)
    neutrals = d["neutral"].astype(np.float64)[None] + np.einsum("km,mnc->knc", rng.normal(size=(characters, len(modes))), modes)
    factors = 1.0 + 0.3 * rng.uniform(-1, 1, size=(characters, expressions))
    offsets = factors[:, :, None, None] * d["expression_deltas"][:expressions].astype(np.float64)[None]
    return CharacterSet.build([f"char{k}" for k in range(characters)], list(neutrals), topo), offsets


def library_characters(grid, characters, library="faces"):
    """(CharacterSet, layout, params) of ``characters`` characters of ``library`` (see the module's
    docstring), deterministic (fixed seeds); layout and params are None for ``ict``."""
    from procedural import character_family, face_layout, local_features, random_params, wide_params

    if library in ("ict", "anny"):
        return offsets_library(characters, 6, library)[0], None, None
    layout = face_layout(grid, grid, eyeballs=True, sphere_res=16)
    params = (wide_params if library == "featured" else random_params)(characters, seed=3)
    chars, _ = character_family(layout, params)
    if library == "featured":  # wider proportions and each character's own local features
        chars = type(chars).build(chars.names, list(chars.neutrals + local_features(layout, characters, seed=4)), chars.topology)
    return chars, layout, params


def build(folder, grid, characters, expressions, dense=False, inbetween=False, textures=0, library="faces"):
    from procedural import _bump

    if library in ("ict", "anny"):
        return build_offsets(folder, characters, expressions, inbetween, library)
    chars, layout, params = library_characters(grid, characters, library)
    n, n_face = chars.topology.n_points, layout.uv.shape[0]
    u, v = layout.uv[:, 0], layout.uv[:, 1]
    rng = np.random.default_rng(7)
    fields = []
    for _ in range(expressions):
        if dense:  # the whole face moves: a smooth field over it
            a, b, c = rng.normal(size=3)
            f = np.zeros(n)
            f[:n_face] = 0.5 + 0.5 * np.sin(a * u + b) * np.cos(c * v)
        else:
            cu, cv = rng.uniform(-0.8, 0.8, 2)
            f = np.zeros(n)
            f[:n_face] = _bump(np.hypot(u - cu, v - cv) / rng.uniform(0.15, 0.4))
        fields.append((f, rng.normal(size=3)))
    uv = np.full((n, 2), 0.5)
    uv[:n_face] = (layout.uv + 1) / 2  # the face's UVs (the eyeballs sit at the centre)
    paths = []
    for k, name in enumerate(chars.names):
        shapes = [(f"shape{e:03d}", f[:, None] * d * (0.05 * params[k][0])) for e, (f, d) in enumerate(fields)]
        path = os.path.join(folder, f"{name}.usdc")
        write_stage(path, name, chars.neutrals[k], chars.topology, shapes, dense=dense, inbetween=inbetween, uv=uv, skel_root=True)
        if textures:  # a layer over it binding its face a skin of textures x textures (diffuse, normal, roughness)
            tone = 0.4 + 0.4 * np.random.default_rng(k).random(3)
            path = _fixtures.load("usd_helpers").textured_character(
                path, os.path.join(folder, f"{name}_skin.usda"), tone, size=textures, seed=k
            )
        paths.append(path)
    return write_sculpt(folder, chars), paths, n


#: Bump when ``build``'s stages change (the cache's key also holds the generators' sources).
FIXTURE_VERSION = 1
CACHE = os.path.join(HERE, ".cache")


def cached_build(*job, cache=CACHE):
    """``build(folder, *job)`` in a folder of ``cache`` kept across runs (the generators are
    deterministic: fixed seeds), keyed by the job's arguments, FIXTURE_VERSION and the sources of
    the generators; made in a temporary folder and renamed, so a run stopped halfway leaves none."""
    import hashlib
    import shutil

    digest = hashlib.sha256(repr((job, FIXTURE_VERSION)).encode())
    for name in ("procedural.py", "usd_helpers.py"):
        digest.update(open(os.path.join(_fixtures.TESTS, name), "rb").read())
    digest.update(open(os.path.join(HERE, "e2e.py"), "rb").read())
    folder = os.path.join(cache, digest.hexdigest()[:16])
    index = os.path.join(folder, "built.json")
    if not os.path.exists(index):
        os.makedirs(cache, exist_ok=True)
        tmp = tempfile.mkdtemp(dir=cache, prefix=".building-")
        try:
            target, paths, n = build(tmp, *job)
            rel = dict(target=os.path.relpath(target, tmp), paths=[os.path.relpath(p, tmp) for p in paths], points=n, job=repr(job))
            with open(os.path.join(tmp, "built.json"), "w") as f:
                json.dump(rel, f)
            os.rename(tmp, folder)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            if not os.path.exists(index):
                raise
    rel = json.load(open(index))
    return os.path.join(folder, rel["target"]), [os.path.join(folder, p) for p in rel["paths"]], rel["points"]


def sculpt_points(chars):
    """The sculpt: a random blend of every character (Dirichlet weights), a little noise on it."""
    n = chars.topology.n_points
    mix = np.random.default_rng(5).dirichlet(np.ones(chars.n_characters))
    return np.einsum("k,knc->nc", mix, chars.neutrals) + 0.01 * np.random.default_rng(6).normal(size=(n, 3))


def write_sculpt(folder, chars):
    """The sculpt (``sculpt_points``) as a stage."""
    sculpt = sculpt_points(chars)
    target = os.path.join(folder, "sculpt.usdc")
    write_stage(target, "Sculpt", sculpt, chars.topology, skel_root=True)
    return target


def offsets_library(characters, expressions, library):
    """(CharacterSet, (K, E, n, 3) offsets) of the ``ict`` or ``anny`` library."""
    if library == "anny":
        import _anny

        return _anny.anny_library(characters, expressions, CACHE)
    return ict_library(characters, expressions)


def build_offsets(folder, characters, expressions, inbetween, library):
    """The ICT or anny library's stages (``offsets_library``), written as ``build`` writes the procedural ones."""
    chars, offsets = offsets_library(characters, expressions, library)
    paths = []
    for k, name in enumerate(chars.names):
        shapes = [(f"shape{e:03d}", offsets[k, e]) for e in range(expressions)]
        path = os.path.join(folder, f"{name}.usdc")
        write_stage(path, name, chars.neutrals[k], chars.topology, shapes, inbetween=inbetween, skel_root=True)
        paths.append(path)
    return write_sculpt(folder, chars), paths, chars.topology.n_points


FLOOR = """
import resource, sys, time
import numpy as np
from pxr import Usd, UsdGeom, UsdSkel
t = time.perf_counter()
for path in sys.argv[1:]:
    stage = Usd.Stage.Open(path)
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            np.array(UsdGeom.Mesh(prim).GetPointsAttr().Get())
        elif prim.IsA(UsdSkel.BlendShape):
            bs = UsdSkel.BlendShape(prim)
            np.array(bs.GetOffsetsAttr().Get()); np.array(bs.GetPointIndicesAttr().Get() or [])
            for ib in bs.GetInbetweens():
                np.array(ib.GetOffsets())
print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
"""


#: Run in the child: its own high-water mark at exit. (ru_maxrss is no use here: Linux folds the
#: forking parent's peak into the child's at exec, so a big benchmark process inflates it.)
PEAK = (
    "import atexit, runpy, sys\n"
    "def peak():\n"
    "    hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1]\n"
    "    sys.stderr.write(f'PEAK {int(hwm) * 1024}\\n')\n"
    "atexit.register(peak)\n"
)


def synth_command(target: str, training: list[str], output: str, *flags: str) -> list[str]:
    """The ``blendsynth synth`` command line of this interpreter (``python -m blendsynth``)."""
    return [sys.executable, "-m", "blendsynth", "synth", "--target", target, "--training", *training, "--output", output, *flags]


def child_peak(cmd) -> tuple[float, float, subprocess.CompletedProcess, float]:
    """Wall time, peak RSS (bytes, the child's VmHWM at exit) and CPU seconds (user + system) of
    ``python ARGS``: cmd[1:] is ``-m MODULE ...`` or ``-c CODE ...``. The CPU time says how much
    of the wall the job had on a shared machine (a one-thread step at cpu/wall 0.5 waited half)."""
    if cmd[1] == "-m":
        code = PEAK + f"sys.argv = [{cmd[2]!r}] + sys.argv[1:]\nrunpy.run_module({cmd[2]!r}, run_name='__main__')\n"
    else:
        code = PEAK + cmd[2]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", code, *cmd[3:]], capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    peaks = [int(l.split()[1]) for l in res.stderr.splitlines() if l.startswith("PEAK ")]
    return wall, float(peaks[-1]) if peaks else float("nan"), res, cpu


#: Region masks of the masks grid: (file ending, channels, stored format)
MASK_FORMATS = {"grey": ("png", 1, "uint8"), "8 float": ("exr", 8, "float"), "16 half": ("exr", 16, "half")}


def write_mask(folder, side, kind="grey"):
    """A region mask of side x side pixels, the left half painted, in one of MASK_FORMATS."""
    import OpenImageIO as oiio

    ext, channels, fmt = MASK_FORMATS[kind]
    px = np.zeros((side, side, channels), np.float32)
    px[:, : side // 2] = 1.0
    path = os.path.join(folder, f"mask.{ext}")
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(side, side, channels, fmt))
    out.write_image(px)
    out.close()
    return path


def run_job(
    label,
    grid,
    characters,
    expressions,
    dense=False,
    inbetween=False,
    mask=0,
    mask_kind="grey",
    textures=0,
    flags=(),
    library="faces",
    cache=True,
) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        t = time.perf_counter()
        job = (grid, characters, expressions, dense, inbetween, textures, library)
        target, training, n = cached_build(*job) if cache else build(folder, *job)
        extra = list(flags)
        if mask:  # a region mask of mask x mask pixels: the left half from the first character
            extra += ["--region-mask", write_mask(folder, mask, mask_kind), "--region-character", "char0"]
        built = time.perf_counter() - t
        out, report = os.path.join(folder, "New.usdc"), os.path.join(folder, "report.json")
        load = os.getloadavg()[0]
        wall, peak, res, cpu = child_peak(synth_command(target, training, out, "--report", report, "--quiet", *extra))
        if not os.path.exists(report):  # the command's last line, not the PEAK line child_peak's child writes at exit
            said = [line for line in res.stderr.splitlines() if line.strip() and not line.startswith("PEAK ")]
            return dict(label=label, error=said[-1] if said else "failed")
        rep = json.load(open(report))
        _, _, fl, _ = child_peak([sys.executable, "-c", FLOOR, target, *training])
        io_seconds, io_peak = (float(x) for x in fl.stdout.split())
        shapes = expressions * (2 if inbetween else 1)
        est = rep["memory_estimate"]
        return dict(
            label=label,
            points=n,
            characters=characters,
            shapes=shapes,
            dense=dense,
            wall=wall,
            cpu=cpu,
            load=load,
            peak=peak,
            estimate=est,
            time_estimate=rep["time_estimate"],
            timings=rep["timings"],
            pool=rep["solver"].get("pool", {}),
            samples=rep["solver"].get("n_samples", 0),
            flags=list(flags),
            solver=rep["solver"]["timings"],
            io_seconds=io_seconds,
            io_peak=io_peak,
            built=built,
        )


def slopes(rows, key):
    out = [None]
    for a, b in zip(rows, rows[1:]):
        if "error" in a or "error" in b or a[key] == b[key]:
            out.append(None)
            continue
        lx = math.log(b[key] / a[key])
        out.append((math.log(b["wall"] / a["wall"]) / lx, math.log(b["peak"] / a["peak"]) / lx))
    return out


def print_rows(title, rows, key):
    print(f"\n{title}")
    print(
        f"  {'job':28s} {'wall':>7s} {'est/wall':>8s} {'peak':>8s} {'estimate':>9s} {'est/peak':>8s}  {'read':>5s} {'compose':>7s} "
        f"{'shapes':>6s} {'write':>5s}  {'I/O floor':>9s} {'cpu':>7s} {'load':>5s}  slope (time, memory)"
    )
    for row, sl in zip(rows, slopes(rows, key)):
        if "error" in row:
            print(f"  {row['label']:28s} {row['error']}")
            continue
        tm = row["timings"]
        shapes = tm.get("read_expressions", 0) + tm.get("synthesize", 0) + tm.get("author_expressions", 0)
        slope = "" if sl is None else f"{sl[0]:.2f}, {sl[1]:.2f}"
        print(
            f"  {row['label']:28s} {row['wall']:6.2f}s {row['time_estimate'] / row['wall']:8.2f} {row['peak'] / 1e9:7.2f}G {row['estimate'] / 1e9:8.2f}G "
            f"{row['estimate'] / row['peak']:8.2f}  {tm['read']:5.2f} {tm['compose']:7.2f} {shapes:6.2f} {tm['write']:5.2f}  "
            f"{row['io_seconds']:8.2f}s {row['cpu']:6.2f}s {row['load']:5.1f}  {slope}"
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--quick",
        action="store_true",
        help="a check that the script works, under a minute on a quiet machine: K = 10 and 24 of each library",
    )
    ap.add_argument("--no-cache", action="store_true", help=f"build every job's stages afresh (default: kept in {CACHE})")
    ap.add_argument(
        "--only",
        choices=["K", "K featured", "K ict", "K anny", "points", "expressions", "search", "masks", "textures", "studio"],
        help="one grid",
    )
    args = ap.parse_args(argv)
    print(
        f"scaling of `blendsynth synth` ({time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores, "
        f"{os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') / 2**30:.0f} GiB)"
    )
    grids = {
        **{
            name: (
                f"characters, {LIBRARY_TITLES[library]}, 6 expressions",
                "characters",
                [
                    (f"K={k} {library}", GRIDS["12k"], k, 6, False, False, 0, "grey", 0, (), library)
                    for k in ((10, 24) if args.quick else (10, 20, 50, 100, 200))
                ],
            )
            for name, library in zip(("K", "K featured", "K ict", "K anny"), LIBRARIES)
        },
        "points": (
            "points at 10 characters, 6 expressions",
            "points",
            [(f"{p} points", GRIDS[p], 10, 6) for p in (("10k", "25k") if args.quick else ("10k", "25k", "50k", "100k", "200k"))],
        ),
        "expressions": (
            "expressions at ~12k points, 10 characters",
            "shapes",
            [
                (f"{e} {'dense' if d else 'sparse'}", GRIDS["12k"], 10, e, d)
                for d in (False, True)
                for e in ((50,) if args.quick else (50, 200, 500))
            ],
        ),
        "search": (
            "the label search at ~12k points, 6 expressions: exhaustive at larger K, other set sizes",
            "characters",
            [
                (label, GRIDS["12k"], k, 6, False, False, 0, "grey", 0, flags)
                for label, k, flags in (
                    ("K=20 exhaustive", 20, ("--label-search", "exhaustive")),
                    ("K=40 exhaustive", 40, ("--label-search", "exhaustive")),
                    ("K=60 exhaustive", 60, ("--label-search", "exhaustive")),
                    ("K=120 --set-size 1", 120, ("--set-size", "1")),
                    ("K=10 --set-size 4", 10, ("--set-size", "4")),
                    ("K=10 --set-size 5", 10, ("--set-size", "5")),
                )[: 2 if args.quick else None]
            ],
        ),
        "masks": (
            "region masks at ~12k points, 10 characters, 6 expressions",
            "points",
            [
                (f"mask {m}^2 {kind}", GRIDS["12k"], 10, 6, False, False, m, kind)
                for m, kind in (
                    ((1024, "grey"),)
                    if args.quick
                    else ((1024, "grey"), (4096, "grey"), (8192, "grey"), (4096, "8 float"), (4096, "16 half"))
                )
            ],
        ),
        "textures": (
            "skin textures (diffuse, normal, roughness) at ~12k points, 6 expressions",
            "characters",
            [
                (f"K={k}, maps {m}^2" + (f" at {cap}" if cap else ""), GRIDS["12k"], k, 6, False, False, 0, "grey", m, flags)
                for k, m, cap in (
                    ((5, 1024, 0),) if args.quick else ((5, 1024, 0), (5, 2048, 0), (5, 4096, 0), (8, 2048, 0), (5, 4096, 1024))
                )
                for flags in [("--texture-resolution", str(cap)) if cap else ()]
            ],
        ),
        "studio": (
            "the studio job",
            "points",
            []
            if args.quick
            else [
                ("60k, K=40, 400+400 sparse", GRIDS["60k"], 40, 400, False, True),
                ("60k, K=40, 400+400, featured", GRIDS["60k"], 40, 400, False, True, 0, "grey", 0, (), "featured"),
            ],
        ),
    }
    every = []
    for name, (title, key, jobs) in grids.items():
        if args.only and args.only != name or not jobs or args.quick and not args.only and not name.startswith("K"):
            continue
        rows = [run_job(*job, cache=not args.no_cache) for job in jobs]
        every += rows
        if name == "expressions":
            for dense in (False, True):
                print_rows(f"{title} ({'dense' if dense else 'sparse'})", [r for r in rows if r.get("dense") == dense], key)
        else:
            print_rows(title, rows, key)
        if name.startswith("K") or name == "studio":
            print_pool(rows)
    print_pool_fit([r for r in every if r["label"].startswith("K=") and " --" not in r["label"] and "exhaustive" not in r["label"]])
    print_honesty(every)
    return 0


def plan_pool(r):
    """The pool the plan expects for row ``r`` (``compose.labelling.cost.pool_cost``), for the search
    its flags ask for (``auto``: pruned above EXHAUSTIVE_LABELS sets; pruned wherever a pool ran).
    Its ``characters`` stand in for the measured pool's in ``counts/pool`` (the report does not
    record them), so that column's Gram term is the expected one."""
    from blendsynth.compose.labelling.cost import pool_cost
    from blendsynth.geometry.candidates import use_pruned

    flags = r.get("flags", [])
    search = flags[flags.index("--label-search") + 1] if "--label-search" in flags else "auto"
    size = int(flags[flags.index("--set-size") + 1]) if "--set-size" in flags else 3
    pruned = bool(r.get("pool")) or use_pruned(search, math.comb(r["characters"], min(size, r["characters"])))

    def on(flag):  # a frame term the flags leave on (a finite value, or the default)
        return flag not in flags or math.isfinite(float(flags[flags.index(flag) + 1]))

    return pool_cost(
        r["characters"], r["samples"], size, r["points"], pruned, on("--transition-cost") and size > 1, on("--compare-positions-above")
    )


def print_pool(rows) -> None:
    """The labelling's share of compose, the pruned search's shared pool's share and what it weighed,
    against what the plan expected (``compose.labelling.cost.pool_cost``: its sets, its seconds, and
    the model's seconds for the counts measured), and the growth of compose and of the pool over K."""
    from blendsynth.compose.labelling.cost import pool_seconds

    done = [r for r in rows if "error" not in r]
    print(
        f"  {'job':28s} {'compose':>7s} {'labelling':>9s} {'pool':>6s} {'share':>5s} {'rounds':>6s} {'bp':>3s} {'sets':>5s} {'samples':>7s} "
        f"{'weighed':>9s} {'fitted':>9s}  {'plan: sets':>10s} {'pool s':>6s} {'est/pool':>8s} {'counts/pool':>11s}  slope (compose, pool)"
    )
    last = None
    for r in done:
        compose, pool = r["timings"]["compose"], r["pool"].get("seconds", 0.0)
        slope = ""
        if last is not None and r["characters"] != last["characters"]:
            lx = math.log(r["characters"] / last["characters"])
            lp = last["pool"].get("seconds", 0.0)
            slope = f"{math.log(compose / last['timings']['compose']) / lx:.2f}, " + (
                f"{math.log(pool / lp) / lx:.2f}" if pool and lp else "-"
            )
        p, plan = r["pool"], plan_pool(r)
        counts = pool_seconds(p.get("weighed", 0), p.get("fitted", 0), plan.characters, r["points"]) if p else 0.0
        ratios = f"{plan.seconds / pool:8.2f} {counts / pool:11.2f}" if pool else f"{'-':>8s} {'-':>11s}"
        print(
            f"  {r['label']:28s} {compose:6.2f}s {r['solver'].get('belief_propagation', 0.0):8.2f}s {pool:5.2f}s {pool / compose:5.2f} "
            f"{p.get('rounds', 0):6.0f} {p.get('propagated', 0):3.0f} {p.get('sets', 0):5.0f} {p.get('samples', 0):7.0f} {p.get('weighed', 0):9.0f} {p.get('fitted', 0):9.0f}  "
            f"{plan.sets:10.0f} {plan.seconds:5.2f}s {ratios}  {slope}"
        )
        last = r
    print_growth(done)


def print_growth(done) -> None:
    """The growth over K: the log-log fit of wall and compose against K (the slope: 1 is linear),
    the K = 50 and K = 200 jobs against the K = 10 one, and the peak memory of the largest."""
    ks = [r["characters"] for r in done]
    if len(set(ks)) < 2:
        return
    lk = np.log(ks)
    fit = {
        key: np.polyfit(lk, np.log([get(r) for r in done]), 1)[0]
        for key, get in (("wall", lambda r: r["wall"]), ("compose", lambda r: r["timings"]["compose"]))
    }
    by_k = {r["characters"]: r for r in done}
    text = f"  growth over K = {min(ks)}-{max(ks)} (log-log fit): wall K^{fit['wall']:.2f}, compose K^{fit['compose']:.2f}"
    first = by_k[min(ks)]
    for k in (50, 200):
        if k in by_k and k != first["characters"]:
            r = by_k[k]
            text += f"; K={k} / K={first['characters']}: wall {r['wall'] / first['wall']:.2f}x, compose {r['timings']['compose'] / first['timings']['compose']:.2f}x"
    big = by_k[max(ks)]
    print(text + f"; peak at K={big['characters']}: {big['peak'] / 1e9:.2f} GB")


def print_pool_fit(rows) -> None:
    """The pool model's constants fitted to the K grids' rows run (``compose.labelling.cost``): the
    expected sets' law (log-log over every library's rows: a library's pools above the middle, another's
    below), the mean rounds, and the factor the seconds constants (TIME_POOL_*) want on these rows."""
    from blendsynth.compose.labelling import cost

    pooled = [r for r in rows if "error" not in r and r.get("pool") and r["pool"].get("seconds", 0) > 0]
    if not pooled:
        return
    x, y = np.log([r["characters"] / 20.0 for r in pooled]), np.log([r["pool"]["sets"] for r in pooled])
    if len(set(x)) > 1:
        slope, intercept = np.polyfit(x, y, 1)
    else:  # one K: the exponent as it is, the sets at K = 20 through these rows
        slope = cost.POOL_SETS_EXPONENT
        intercept = float(np.mean(y - slope * x))
    rounds = float(np.mean([r["pool"]["rounds"] for r in pooled]))
    scale = []
    for r in pooled:
        p = r["pool"]
        scale.append(p["seconds"] / cost.pool_seconds(p["weighed"], p["fitted"], plan_pool(r).characters, r["points"]))
    est = [plan_pool(r).seconds / r["pool"]["seconds"] for r in pooled]
    print(
        f"\nthe pool's model on {len(pooled)} jobs: plan/measured pool seconds {min(est):.2f}-{max(est):.2f}x; fitted: "
        f"POOL_SETS_AT_20 = {math.exp(intercept):.0f} (now {cost.POOL_SETS_AT_20:.0f}), POOL_SETS_EXPONENT = {slope:.2f} "
        f"(now {cost.POOL_SETS_EXPONENT:.2f}), rounds {rounds:.1f} (now {cost.POOL_EXPECTED_ROUNDS:.1f}), TIME_POOL_* x "
        f"{math.exp(np.mean(np.log(scale))):.2f} (spread {min(scale):.2f}-{max(scale):.2f}x)"
    )


#: What the plan promises (issue 37): its memory estimate within 1.5x of the peak, its time within 2x of the wall.
MEMORY_BOUND, TIME_BOUND = 1.5, 2.0


def print_honesty(rows) -> None:
    """The estimates' ratios over every row run, the rows outside the plan's bounds, and the jobs that failed."""
    done = [r for r in rows if "error" not in r]
    if done:
        mem = [r["estimate"] / r["peak"] for r in done]
        tim = [r["time_estimate"] / r["wall"] for r in done]
        print(f"\nestimates over {len(done)} jobs: memory/peak {min(mem):.2f}-{max(mem):.2f}x, time/wall {min(tim):.2f}-{max(tim):.2f}x")
        for r, m, t in zip(done, mem, tim):
            if not 1 / MEMORY_BOUND <= m <= MEMORY_BOUND or not 1 / TIME_BOUND <= t <= TIME_BOUND:
                print(f"  outside the bounds ({MEMORY_BOUND}x memory, {TIME_BOUND}x time): {r['label']}: memory {m:.2f}x, time {t:.2f}x")
    for r in rows:  # every failed job, also when none ran
        if "error" in r:
            print(f"  failed: {r['label']}: {r['error']}")


if __name__ == "__main__":
    sys.exit(main())
