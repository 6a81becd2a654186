"""`blendsynth watch`: re-solves on every save, keeps the last good result on a broken one, Ctrl-C exits 0."""

from __future__ import annotations

import pytest
import contextlib
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom, Vt

from test_session import TRAINING, SCULPT, mesh_points, nose_edit, set_points

pytestmark = pytest.mark.slow  # every test here takes seconds: left out of the fast suite (`-m "not slow"`)

#: How long a line of `watch` may take to come. Generous: one timed out at 60 s on a loaded
#: machine (a save, a quick and an exact solve each waiting for a CPU); nothing here waits for
#: time to pass, only for lines, so a loaded machine makes the test slower, never wrong.
#: BLENDSYNTH_TEST_TIMEOUT overrides it.
TIMEOUT = float(os.environ.get("BLENDSYNTH_TEST_TIMEOUT", "240"))


class Watcher:
    """`blendsynth watch` in a subprocess, its stderr lines in a queue."""

    def __init__(self, *args, cwd):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "blendsynth", "watch", *args],
            cwd=cwd,
            stderr=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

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
            line = w.wait_for("quick result")
            assert "sculpt.usdc saved" in line and "s (compose" in line
            w.wait_for("exact result")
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
        w.proc.wait()
        w.reader.join(timeout=TIMEOUT)  # the pipe's end reached: then closed (an open one is a ResourceWarning)
        w.proc.stderr.close()


def test_watch_refuses_bad_inputs_before_watching(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "blendsynth",
            "watch",
            "--target",
            str(tmp_path / "nope.usdc"),
            "--training",
            *TRAINING,
            "--output",
            str(tmp_path / "New.usdc"),
        ],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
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
        line = w.wait_for("quick result")
        assert "edits.usda saved" in line
        assert np.abs(mesh_points(str(out)) - first)[near].max() > 0
        w.proc.send_signal(signal.SIGINT)
        assert w.proc.wait(timeout=TIMEOUT) == 0
    finally:
        if w.proc.poll() is None:
            w.proc.kill()
        w.proc.wait()
        w.reader.join(timeout=TIMEOUT)  # the pipe's end reached: then closed (an open one is a ResourceWarning)
        w.proc.stderr.close()


@contextlib.contextmanager
def watching(tmp_path, sculpt, *extra, training=TRAINING):
    """A running watch (killed on the way out if the test did not stop it) and its output."""
    out = tmp_path / "out" / "New.usdc"
    w = Watcher("--target", str(sculpt), "--training", *training, "--output", str(out), "--debounce", "100", *extra, cwd=tmp_path)
    try:
        w.wait_for("watching")
        yield w, out
    finally:
        if w.proc.poll() is None:
            w.proc.kill()
        w.proc.wait()
        w.reader.join(timeout=TIMEOUT)  # the pipe's end reached: then closed (an open one is a ResourceWarning)
        w.proc.stderr.close()


def stop_watch(w):
    w.proc.send_signal(signal.SIGINT)
    assert w.proc.wait(timeout=TIMEOUT) == 0
    assert not any("Traceback" in l or "internal error" in l for l in w.seen), w.seen


def test_watch_reads_a_training_character_again_when_its_file_changes_in_place(tmp_path):
    """A crate file is memory-mapped: rewritten (cp) or truncated in place, it must never be read from again."""
    training = []
    for p in TRAINING:
        shutil.copy(p, tmp_path)
        training.append(str(tmp_path / os.path.basename(p)))
    sculpt = tmp_path / "sculpt.usdc"
    shutil.copy(SCULPT, sculpt)
    with watching(tmp_path, sculpt, training=training) as (w, out):
        with open(training[0], "r+b") as f:  # truncated in place: a Bus error if anything still read the old mapping
            f.truncate(1000)
        edited, _ = nose_edit(mesh_points(str(sculpt)), 0.02)
        set_points(str(sculpt), edited)
        line = w.wait_for("error:")
        assert "Ada.usdc" in line and "unchanged" in line
        with open(training[0], "wb") as f:  # cp over it: same inode, new contents
            f.write(Path(TRAINING[1]).read_bytes())
        set_points(str(sculpt), nose_edit(edited, 0.02)[0])
        w.wait_for("changed on disk: reading the training characters again")
        assert w.proc.poll() is None
        stop_watch(w)


def test_watch_refuses_a_sculpt_saved_in_other_units(tmp_path):
    sculpt = tmp_path / "sculpt.usda"
    Usd.Stage.Open(SCULPT).Export(str(sculpt))
    with watching(tmp_path, sculpt) as (w, out):
        good = out.read_bytes()
        stage = Usd.Stage.Open(str(sculpt))
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.GetRootLayer().Save()
        line = w.wait_for("error:")
        assert "metersPerUnit 1" in line and "training characters were read for metersPerUnit 0.01" in line
        time.sleep(0.3)
        assert out.read_bytes() == good
        stop_watch(w)


def test_a_sculpt_replaced_by_a_fifo_is_a_warning_and_the_watch_goes_on_when_it_comes_back(tmp_path):
    sculpt = tmp_path / "sculpt.usdc"
    shutil.copy(SCULPT, sculpt)
    with watching(tmp_path, sculpt) as (w, out):
        good = out.read_bytes()
        os.unlink(sculpt)
        os.mkfifo(sculpt)  # nothing ever writes to it: a reader that opened it would block for ever
        line = w.wait_for("warning:")
        assert f"{sculpt} is a FIFO, not a file" in line and "unchanged" in line
        assert out.read_bytes() == good
        fresh = tmp_path / "fresh.usdc"
        shutil.copy(SCULPT, fresh)
        edited, _ = nose_edit(mesh_points(str(fresh)), 0.02)
        set_points(str(fresh), edited)
        os.replace(fresh, sculpt)  # the sculpt comes back
        w.wait_for("exact result")
        assert out.read_bytes() != good
        stop_watch(w)


def test_watch_follows_a_sculpt_whose_folder_is_made_again_and_a_retargeted_link(tmp_path):
    folder = tmp_path / "work"
    folder.mkdir()
    shutil.copy(SCULPT, folder / "a.usdc")
    shutil.copy(SCULPT, folder / "b.usdc")
    link = folder / "sculpt.usdc"
    link.symlink_to("a.usdc")
    with watching(tmp_path, link) as (w, out):
        edited, _ = nose_edit(mesh_points(str(folder / "b.usdc")), 0.03)
        set_points(str(folder / "b.usdc"), edited)
        tmp_link = folder / "new_link"
        tmp_link.symlink_to("b.usdc")
        os.replace(tmp_link, link)  # `ln -sfn`: the link now names b.usdc
        w.wait_for("exact result")
        assert np.allclose(mesh_points(str(out)), edited, atol=0.05 * np.ptp(edited))
        first = out.read_bytes()
        shutil.rmtree(folder)  # the folder removed and made again (a checkout, a sync)
        time.sleep(0.3)
        folder.mkdir()
        shutil.copy(SCULPT, folder / "a.usdc")
        set_points(str(folder / "a.usdc"), nose_edit(mesh_points(str(folder / "a.usdc")), -0.03)[0])
        link.symlink_to("a.usdc")
        w.wait_for("exact result")
        assert out.read_bytes() != first
        stop_watch(w)


def test_watch_keeps_writing_an_overlay_that_the_sculpt_sublayers(tmp_path):
    """As the README suggests: the overlay sublayered over the sculptor's file to see the results there."""
    from pxr import Sdf

    base = tmp_path / "base.usdc"
    shutil.copy(SCULPT, base)
    overlay = tmp_path / "results.usda"
    root = tmp_path / "sculpt.usda"
    out = tmp_path / "out" / "New.usdc"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "blendsynth",
            "synth",
            "--target",
            str(base),
            "--training",
            *TRAINING,
            "--output",
            str(out),
            "--overlay",
            str(overlay),
            "--quiet",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    layer = Sdf.Layer.CreateNew(str(root))
    layer.subLayerPaths = ["./results.usda", "./base.usdc"]
    src = Usd.Stage.Open(str(base))
    layer.defaultPrim = src.GetDefaultPrim().GetName()
    layer.Save()
    with watching(tmp_path, root, "--overlay", str(overlay)) as (w, out):
        before = overlay.read_bytes()
        for amount in (0.02, -0.02):
            set_points(str(base), nose_edit(mesh_points(str(base)), amount)[0])
            line = w.wait_for("quick result")
            assert "base.usdc saved" in line
            w.wait_for("exact result")
        assert overlay.read_bytes() != before
        time.sleep(1.0)  # writing the overlay is no save of the sculpt: no loop
        assert not [l for l in w.seen if "results.usda saved" in l]
        stop_watch(w)


def broad_edit(points, amount=0.01):
    """The whole face made a little wider at the cheeks (a change all over, not a local one)."""
    diag = np.linalg.norm(np.ptp(points, axis=0))
    x = (points[:, 0] - points[:, 0].mean()) / np.ptp(points[:, 0])
    out = points.copy()
    out[:, 0] += amount * diag * np.sin(np.pi * x)
    return out


@pytest.mark.kernels
def test_the_file_watch_leaves_is_what_synth_and_convert_of_its_recipe_write(tmp_path):
    """After a local edit and then a broad one, once saves stop: the same bytes as the farm's job."""
    sculpt = tmp_path / "sculpt.usdc"
    shutil.copy(SCULPT, sculpt)
    with watching(tmp_path, sculpt, "--set-size", "2") as (w, out):
        set_points(str(sculpt), nose_edit(mesh_points(str(sculpt)), 0.03)[0])
        w.wait_for("exact result")
        set_points(str(sculpt), broad_edit(mesh_points(str(sculpt))))
        quick_line = w.wait_for("quick result")
        assert "sculpt.usdc saved" in quick_line
        exact_line = w.wait_for("exact result")
        assert "as blendsynth synth writes it" in exact_line
        watched = out.read_bytes()
        stop_watch(w)
    farm = tmp_path / "farm" / "New.usdc"
    recipe = tmp_path / "recipe.usda"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "blendsynth",
            "synth",
            "--target",
            str(sculpt),
            "--training",
            *TRAINING,
            "--output",
            str(farm),
            "--set-size",
            "2",
            "--save-recipe",
            str(recipe),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert r.returncode == 0, r.stderr
    assert farm.read_bytes() == watched
    converted = tmp_path / "conv" / "New.usdc"
    r = subprocess.run(
        [sys.executable, "-m", "blendsynth", "convert", str(recipe), "--output", str(converted), "--quiet"],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert r.returncode == 0, r.stderr
    assert converted.read_bytes() == watched
    v = subprocess.run([sys.executable, "-m", "blendsynth", "validate", "--strict", str(out)], capture_output=True, text=True)
    assert v.returncode == 0, v.stdout


def test_a_quick_result_is_marked_as_a_preview_and_validate_strict_refuses_it(tmp_path):
    from blendsynth import Session

    session = Session(SCULPT, TRAINING)
    first = session.solve()
    assert first.exact  # the first solve is cold
    edited, _ = nose_edit(first.sculpt, 0.03)
    quick = session.solve(edited)
    assert not quick.exact
    rep = session.write(str(tmp_path / "Quick.usdc"))
    assert rep.solve == "quick"
    stage = Usd.Stage.Open(str(tmp_path / "Quick.usdc"))
    prov = dict(stage.GetRootLayer().customLayerData["blendsynth"])
    assert "quick warm solve" in prov["preview"]
    v = subprocess.run([sys.executable, "-m", "blendsynth", "validate", str(tmp_path / "Quick.usdc")], capture_output=True, text=True)
    assert v.returncode == 0 and "warning:" in v.stdout and "a preview written by a quick warm solve" in v.stdout
    v = subprocess.run(
        [sys.executable, "-m", "blendsynth", "validate", "--strict", str(tmp_path / "Quick.usdc")], capture_output=True, text=True
    )
    assert v.returncode == 1
    exact = session.solve_exact(edited)
    assert exact.exact and session.write(str(tmp_path / "Exact.usdc")).solve == "exact"
    stage = Usd.Stage.Open(str(tmp_path / "Exact.usdc"))
    assert "preview" not in dict(stage.GetRootLayer().customLayerData["blendsynth"])
