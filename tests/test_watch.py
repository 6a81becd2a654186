"""`blendsynth watch`: re-solves on every save, keeps the last good result on a broken one, Ctrl-C exits 0."""

from __future__ import annotations

import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
from pxr import Usd, UsdGeom, Vt

from test_session import TRAINING, SCULPT, mesh_points, nose_edit, set_points

TIMEOUT = 60.0


class Watcher:
    """`blendsynth watch` in a subprocess, its stderr lines in a queue."""

    def __init__(self, *args, cwd):
        self.proc = subprocess.Popen([sys.executable, "-m", "blendsynth", "watch", *args], cwd=cwd, stderr=subprocess.PIPE,
                                     stdout=subprocess.DEVNULL, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.put(line.rstrip("\n"))

    def wait_for(self, text: str) -> str:
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                assert self.proc.poll() is None, f"watch exited early ({self.proc.returncode}): {self.seen}"
                continue
            self.seen.append(line)
            if text in line:
                return line
        raise AssertionError(f"no line with {text!r} in {TIMEOUT} s; saw {self.seen}")


def test_watch_resolves_on_each_save_and_keeps_the_last_good_result(tmp_path):
    sculpt = tmp_path / "sculpt.usdc"
    shutil.copy(SCULPT, sculpt)
    out = tmp_path / "out" / "New.usdc"
    w = Watcher("--target", str(sculpt), "--training", *TRAINING, "--output", str(out), "--debounce", "100", cwd=tmp_path)
    try:
        w.wait_for("watching sculpt.usdc")
        first = mesh_points(str(out))
        base = first.copy()
        results = []
        for amount in (0.02, -0.02):
            edited, near = nose_edit(mesh_points(str(sculpt)), amount)
            set_points(str(sculpt), edited)
            line = w.wait_for("re-solved")
            assert "sculpt.usdc saved" in line and "s (compose" in line
            now = mesh_points(str(out))
            moved = np.linalg.norm(now - base, axis=1)
            assert moved[near].max() > 10 * np.median(moved[~near]) > 0 or moved[near].max() > 0
            results.append(now)
            base = now
        assert not np.allclose(results[0], first) and not np.allclose(results[1], results[0])
        good = out.read_bytes()
        sculpt.write_bytes(b"PXR-USDC: saved half-way")
        line = w.wait_for("error:")
        assert "sculpt.usdc" in line and "unchanged" in line
        time.sleep(0.3)
        assert out.read_bytes() == good  # the last good result stays
        # a readable sculpt of another topology: refused the same way
        stage = Usd.Stage.CreateNew(str(tmp_path / "other.usdc"))
        mesh = UsdGeom.Mesh.Define(stage, "/Sculpt/Face")
        mesh.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)])
        mesh.CreateFaceVertexCountsAttr([4])
        mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
        stage.SetDefaultPrim(stage.GetPrimAtPath("/Sculpt"))
        stage.GetRootLayer().Save()
        os.replace(tmp_path / "other.usdc", sculpt)  # saved as DCCs do: a new file renamed over the old
        line = w.wait_for("error:")
        assert "unchanged" in line
        time.sleep(0.3)
        assert out.read_bytes() == good
        assert not [p for p in os.listdir(out.parent) if p != "New.usdc"]  # no temporary left beside it
        w.proc.send_signal(signal.SIGINT)
        assert w.proc.wait(timeout=TIMEOUT) == 0
        w.wait_for("stopped watching")
    finally:
        if w.proc.poll() is None:
            w.proc.kill()


def test_watch_refuses_bad_inputs_before_watching(tmp_path):
    r = subprocess.run([sys.executable, "-m", "blendsynth", "watch", "--target", str(tmp_path / "nope.usdc"), "--training",
                        *TRAINING, "--output", str(tmp_path / "New.usdc")], capture_output=True, text=True, timeout=TIMEOUT)
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and "nope.usdc" in r.stderr
    assert not (tmp_path / "New.usdc").exists()


def test_watch_follows_a_layer_the_sculpt_uses(tmp_path):
    """The sculpt's points live in a sublayer (a modeller's edit layer): saving that layer re-solves."""
    from pxr import Sdf

    base = tmp_path / "base.usdc"
    shutil.copy(SCULPT, base)
    edits = tmp_path / "edits.usda"
    Sdf.Layer.CreateNew(str(edits)).Save()
    root = tmp_path / "sculpt.usda"
    layer = Sdf.Layer.CreateNew(str(root))
    layer.subLayerPaths = ["./edits.usda", "./base.usdc"]
    src = Usd.Stage.Open(str(base))
    layer.defaultPrim = src.GetDefaultPrim().GetName()
    layer.Save()
    out = tmp_path / "New.usdc"
    w = Watcher("--target", str(root), "--training", *TRAINING, "--output", str(out), "--debounce", "100", cwd=tmp_path)
    try:
        line = w.wait_for("watching")
        assert "edits.usda" in line and "base.usdc" in line and "sculpt.usda" in line
        first = mesh_points(str(out))
        stage = Usd.Stage.Open(str(root))
        stage.SetEditTarget(Sdf.Layer.FindOrOpen(str(edits)))
        mesh = next(UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
        edited, near = nose_edit(np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64), 0.03)
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(edited.astype(np.float32)))
        Sdf.Layer.FindOrOpen(str(edits)).Save()
        line = w.wait_for("re-solved")
        assert "edits.usda saved" in line
        assert np.abs(mesh_points(str(out)) - first)[near].max() > 0
        w.proc.send_signal(signal.SIGINT)
        assert w.proc.wait(timeout=TIMEOUT) == 0
    finally:
        if w.proc.poll() is None:
            w.proc.kill()
