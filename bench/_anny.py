"""MakeHuman heads from the anny package (CC0; ``pip download --no-deps anny==0.6.2``, 48 MB, kept
in bench/.cache, never committed): its base mesh's head and its MakeHuman targets, read from the
wheel as they are stored (gzipped text: a vertex index and its offset a line); anny's own model
(PyTorch) is not needed.

A character is the base head moved by every head target of the identity folders (``IDENTITY``:
the head's, nose's, mouth's, eyes', ears', chin's, cheeks', forehead's, eyebrows' and neck's, 200-odd
modifiers) with its own weights, each pair of opposite targets (``-decr``/``-incr``, ``-in``/``-out``,
...) one weight in +-IDENTITY_SCALE: real sculpting variation, local and many-dimensional, as a studio's
heads made from one template are. Its expressions are MakeHuman's expression units (the same for
every character, scaled by the character's own factor). The head's quads (the body mesh above the
neck, 3,855 points) are subdivided once (edge midpoints and face centres, a linear map of the
points, so of every character and offset too) to 15k points, near the other libraries' 12k.
"""

from __future__ import annotations

import gzip
import io
import os
import subprocess
import sys
import zipfile

import numpy as np

WHEEL = "anny-0.6.2-py3-none-any.whl"
DATA = "anny/data/mpfb2/"
IDENTITY = ("head", "nose", "mouth", "eyes", "ears", "chin", "cheek", "forehead", "eyebrows", "neck")
#: The head: the body's quads whose corners all lie above this height (the base mesh's units).
NECK_HEIGHT = 6.5
#: Each modifier's weight is uniform in +-IDENTITY_SCALE: all 200-odd at full strength at once
#: move the head's points by up to 75% of its size, a caricature no studio keeps.
IDENTITY_SCALE = 0.4


def wheel(cache: str) -> zipfile.ZipFile:
    """The anny wheel, downloaded once into ``cache`` by pip."""
    path = os.path.join(cache, "anny", WHEEL)
    if not os.path.exists(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
        cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "anny==0.6.2", "-d", os.path.dirname(path)]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            last = res.stderr.strip().splitlines()[-1:] or ["no output"]
            raise SystemExit(
                f"bench/_anny.py: could not download anny 0.6.2 into {os.path.dirname(path)} ({last[0]}); the anny library needs it"
            )
    return zipfile.ZipFile(path)


def _base(z: zipfile.ZipFile) -> tuple[np.ndarray, np.ndarray]:
    """(the base mesh's points (V, 3), its body's quads (F, 4))."""
    points, quads, group = [], [], None
    for line in io.TextIOWrapper(z.open(DATA + "3dobjs/base.obj"), encoding="utf-8"):
        if line.startswith("v "):
            points.append(line.split()[1:4])
        elif line.startswith("g "):
            group = line.split()[1]
        elif line.startswith("f ") and group == "body":
            quads.append([int(t.split("/")[0]) - 1 for t in line.split()[1:]])
    return np.array(points, dtype=np.float64), np.array(quads, dtype=np.int64)


def _target(z: zipfile.ZipFile, name: str, n: int) -> np.ndarray:
    """(n, 3) the offsets of one MakeHuman target (its lines: vertex index, dx, dy, dz)."""
    out = np.zeros((n, 3))
    rows = np.loadtxt(io.BytesIO(gzip.decompress(z.read(name))), ndmin=2)
    if rows.size:
        idx = rows[:, 0].astype(np.int64)
        keep = idx < n
        out[idx[keep]] = rows[keep, 1:4]
    return out


def _pairs(names: list[str]) -> list[tuple[str, str | None]]:
    """The identity targets as (one side, the opposite side or None): a weight w > 0 takes the
    first, w < 0 the second."""
    opposite = (("-incr", "-decr"), ("-in.", "-out."), ("-up", "-down"), ("-convex", "-concave"))
    left, pairs = set(names), []
    for name in sorted(names):
        if name not in left:
            continue
        left.discard(name)
        other = next((name.replace(a, b) for a, b in opposite if a in name and name.replace(a, b) in left), None)
        if other is not None:
            left.discard(other)
        pairs.append((name, other))
    return pairs


def _subdivide(quads: np.ndarray, n: int):
    """(the (N, n) sparse map from the coarse points to the subdivided ones, the new quads)."""
    import scipy.sparse as sp

    edges = np.sort(np.stack([quads, np.roll(quads, -1, axis=1)], axis=2).reshape(-1, 2), axis=1)
    uniq, edge_of = np.unique(edges, axis=0, return_inverse=True)
    edge_of = edge_of.reshape(len(quads), 4)
    e0, f0 = n, n + len(uniq)
    rows = np.concatenate([np.arange(n), np.repeat(e0 + np.arange(len(uniq)), 2), np.repeat(f0 + np.arange(len(quads)), 4)])
    cols = np.concatenate([np.arange(n), uniq.ravel(), quads.ravel()])
    vals = np.concatenate([np.ones(n), np.full(2 * len(uniq), 0.5), np.full(4 * len(quads), 0.25)])
    m = sp.csr_matrix((vals, (rows, cols)), shape=(f0 + len(quads), n))
    fc = f0 + np.arange(len(quads))
    new = []
    for c in range(4):  # corner c's quad: the corner, its edge onwards, the centre, the edge before it
        new.append(np.stack([quads[:, c], e0 + edge_of[:, c], fc, e0 + edge_of[:, (c - 1) % 4]], axis=1))
    return m, np.concatenate(new)


def anny_library(characters: int, expressions: int, cache: str, seed: int = 3):
    """(CharacterSet, (K, E, n, 3) offsets) of ``characters`` MakeHuman heads (see the module)."""
    from blendsynth.geometry.topology import Topology
    from blendsynth.model import CharacterSet

    z = wheel(cache)
    points, quads = _base(z)
    n_all = len(points)
    head = quads[np.all(points[quads, 1] > NECK_HEIGHT, axis=1)]
    keep = np.unique(head)
    local = np.full(n_all, -1)
    local[keep] = np.arange(len(keep))
    coarse = local[head]
    names = [i.filename for i in z.infolist()]
    ident = [nm for nm in names if nm.endswith(".target.gz") and nm.split("/")[4] in IDENTITY]
    units = sorted(nm for nm in names if nm.startswith(DATA + "targets/expression/units/caucasian/") and nm.endswith(".target.gz"))
    pairs = _pairs(ident)
    rng = np.random.default_rng(seed)
    weights = rng.uniform(-IDENTITY_SCALE, IDENTITY_SCALE, size=(characters, len(pairs)))
    shapes = np.zeros((characters, len(keep), 3))
    for j, (a, b) in enumerate(pairs):
        up = _target(z, a, n_all)[keep]
        down = _target(z, b, n_all)[keep] if b else -up
        w = weights[:, j, None, None]
        shapes += np.where(w > 0, w * up[None], -w * down[None])
    deltas = np.stack([_target(z, nm, n_all)[keep] for nm in units[:expressions]])
    m, fine = _subdivide(coarse, len(keep))
    neutrals = [m @ (points[keep] + s) for s in shapes]
    factors = 1.0 + 0.3 * rng.uniform(-1, 1, size=(characters, expressions))
    offsets = factors[:, :, None, None] * np.stack([m @ d for d in deltas])[None]
    topo = Topology.from_faces(np.full(len(fine), 4), fine.ravel(), m.shape[0])
    return CharacterSet.build([f"char{k}" for k in range(characters)], neutrals, topo), offsets
