"""The Blender side of tests/test_blender_publish.py (Publish: the worker thread, the cancel token, the
folder left exactly as it was): run with a Python that has the ``bpy`` wheel (blendsynth[blender]).

python bpy_publish_steps.py collection SPEC.json  # publish from a collection, here and on a worker thread; failures
python bpy_publish_steps.py folder SPEC.json      # publish from a training folder; failures, a cancel, `//` paths
"""

import json
import os
import sys
import time

import bpy

from bpy_steps import _avatar_scene, _try, _with_sculpt


def tried(op) -> str | None:
    """The one line an operator reports as its error (``_try``'s, without its newline), or None."""
    line = _try(op)
    return None if line is None else line.strip()


def snapshot(folder: str) -> dict:
    """{path under ``folder``: its bytes (a folder: None)} of everything in it, hidden files too; None
    when there is no ``folder``."""
    if not os.path.lexists(folder):
        return None
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs:
            out[os.path.relpath(os.path.join(root, name), folder)] = None
        for name in files:
            with open(os.path.join(root, name), "rb") as f:
                out[os.path.relpath(os.path.join(root, name), folder)] = f.read().hex()
    return out


def on_worker(filepath: str, cancel_at: str | None = None) -> dict:
    """What the panel's Publish runs (its modal operator polls the same): ``start_publish`` here,
    the job on a ``BackgroundJob``'s worker thread, ``end_publish``; cancelled (the job's token, as
    Esc does) at its first progress step starting with ``cancel_at``. The request and the error line."""
    from blendsynth.hosts.blender import operators

    class CancelledAt(operators.BackgroundJob):
        def _progress(self, stage: str, fraction: float) -> None:
            super()._progress(stage, fraction)
            if cancel_at is not None and stage.startswith(cancel_at):
                self.cancel()

    publishing = operators.start_publish(bpy.context, filepath)
    job = CancelledAt(publishing.req)
    while not job.done:
        time.sleep(0.02)
    try:
        operators.end_publish(publishing, job.outcome)
        error = None
    except Exception as e:  # noqa: BLE001 - the line Blender would report
        error = f"{type(e).__name__}: {operators.one_line(e)}"
    req = publishing.req
    return {"target": req.target, "training": list(req.training), "convert_units": req.job.convert_units, "error": error}


class _Event:
    def __init__(self, type: str, value: str = "NOTHING"):
        self.type, self.value = type, value


class _WindowManager:
    """What the modal operator asks of Blender's window manager, recorded."""

    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        return lambda *args, **kwargs: self.calls.append(name)


class _Context:
    """bpy.context, with the window manager, window and workspace of the event loop the bpy module has not."""

    def __init__(self):
        self.window_manager, self.window, self.status = _WindowManager(), None, []
        self.workspace = self

    def status_text_set(self, text):
        self.status.append(text)

    def __getattr__(self, name):
        return getattr(bpy.context, name)


def modal(operator_class, method: str, esc_at: str | None = None, **props) -> dict:
    """The panel's path of ``operator_class`` as Blender's event loop runs it: ``method`` (invoke, or
    the execute the file browser calls), then timer events into its ``modal`` until it ends, Esc
    pressed once the job's step starts with ``esc_at`` ("": at once, while the job reads). What it returned and reported."""
    from blendsynth.hosts.blender.operators import OnWorkerThread

    class Driven(OnWorkerThread):
        def __init__(self):
            self.reports = []
            self.__dict__.update(props)  # the operator's properties (filepath, on_worker)

        def report(self, kind, line):
            self.reports.append([sorted(kind)[0], line])

    op, context = Driven(), _Context()
    args = (context, _Event("NONE")) if method == "invoke" else (context,)
    returned = [sorted(getattr(operator_class, method)(op, *args))[0]]
    while returned[-1] in ("RUNNING_MODAL", "PASS_THROUGH"):
        if esc_at is not None and op._job.stage.startswith(esc_at):
            op.modal(context, _Event("ESC", "PRESS"))
            esc_at = None
        time.sleep(0.02)
        returned.append(sorted(op.modal(context, _Event("TIMER")))[0])
    calls = context.window_manager.calls
    return {
        "returned": [returned[0], returned[-1]],
        "reports": op.reports,
        "progress": [calls.count("progress_begin"), calls.count("progress_end"), "progress_update" in calls],
        "status": [any(t and "Esc cancels" in t for t in context.status), context.status[-1] if context.status else "none"],
    }


def failing_publish(filepath: str, stage: str) -> str | None:
    """The script's Publish (bpy.ops, the job here) with a failure injected into the job at its first
    progress step starting with ``stage`` (the sculpt stage and training files are written by then)."""
    from blendsynth.hosts.blender import operators

    real = operators.synth_stages

    def failing(req, progress, *args):
        def injected(step: str, fraction: float) -> None:
            if step.startswith(stage):
                raise OSError(28, "No space left on device (injected)")
            progress(step, fraction)

        return real(req, injected, *args)

    operators.synth_stages = failing
    try:
        return tried(lambda: bpy.ops.blendsynth.publish(filepath=filepath))
    finally:
        operators.synth_stages = real


def _failures(spec: dict) -> dict:
    """A publish over an earlier one that fails (injected) or is cancelled after its sculpt was
    written, and one into a folder that did not exist: each folder as it was."""
    from blendsynth.hosts.blender import operators

    pub, fresh = os.path.dirname(spec["out"]), os.path.dirname(spec["fresh_out"])
    before = snapshot(pub)
    out = {"failed": failing_publish(spec["out"], "synthesize: shape 2")}
    out["failed_same"] = snapshot(pub) == before
    out["cancelled"] = on_worker(spec["out"], cancel_at="synthesize: shape 2")["error"]
    out["cancelled_same"] = snapshot(pub) == before
    out["cancelled_at_once"] = on_worker(spec["out"], cancel_at="read")["error"]
    out["cancelled_at_once_same"] = snapshot(pub) == before
    out["fresh_failed"] = failing_publish(spec["fresh_out"], "compose")
    out["fresh_left"] = snapshot(fresh)
    out["while_publishing"] = _while_publishing(operators, spec["fresh_out"])
    return out


def _while_publishing(operators, filepath: str) -> dict:
    """``start_publish`` wrote the sculpt stage beside the asset (so the failures above came after it);
    a second publish of the asset (another name, the same stem) is refused while it runs; abandoned:
    nothing left."""
    publishing = operators.start_publish(bpy.context, filepath)
    written = os.path.isfile(publishing.req.target)
    second = tried(lambda: bpy.ops.blendsynth.publish(filepath=os.path.splitext(filepath)[0] + ".usda"))
    publishing.abandon()
    return {"sculpt_written": written, "second": second, "left": os.path.lexists(os.path.dirname(filepath))}


def _panel(spec: dict) -> dict:
    """Publish and Synthesize as the panel runs them (the modal operator, driven as Blender's event
    loop would): a publish to ``spec["panel_out"]``; one over ``spec["out"]`` and a Synthesize, each
    with Esc pressed while the job runs (after Publish wrote its sculpt stage)."""
    from blendsynth.hosts.blender import operators

    publish = operators.BLENDSYNTH_OT_publish
    before = snapshot(os.path.dirname(spec["out"]))
    out = {"panel": modal(publish, "execute", filepath=spec["panel_out"], on_worker=True)}
    out["panel_esc"] = modal(publish, "execute", esc_at="", filepath=spec["out"], on_worker=True)
    out["panel_esc_same"] = snapshot(os.path.dirname(spec["out"])) == before
    out["panel_synthesize_esc"] = modal(operators.BLENDSYNTH_OT_synthesize, "invoke", esc_at="")
    out["panel_result"] = bpy.context.scene.blendsynth.result is not None
    return out


def _scene() -> dict:
    """How many of each kind of data-block the file has, and the sculpt's points: what Publish must leave as it was."""
    kinds = ("objects", "meshes", "collections", "materials", "images", "armatures", "shape_keys", "node_groups")
    sculpt = bpy.context.scene.blendsynth.sculpt
    meshes = [sculpt, *sculpt.children_recursive]
    return {
        "counts": {k: len(getattr(bpy.data, k)) for k in kinds},
        "points": [[list(v.co) for v in o.data.vertices] for o in meshes if o.type == "MESH"],
        "result": bpy.context.scene.blendsynth.result is not None,
    }


def collection(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    from blendsynth.hosts.blender import addon as ours

    _avatar_scene(ours, spec, "collection")
    scene = _scene()
    out = {"script": tried(lambda: bpy.ops.blendsynth.publish(filepath=spec["out"]))}
    out["worker"] = on_worker(spec["worker_out"])
    out["scene_unchanged"] = _scene() == scene and not scene["result"]
    out.update(_failures(spec))
    ours.unregister()
    print("BLENDSYNTH_PUBLISH_COLLECTION " + json.dumps(out))


def folder(spec_path: str) -> None:
    spec = json.load(open(spec_path))
    ours, _, _ = _with_sculpt(spec)
    scene = _scene()
    out = {"script": tried(lambda: bpy.ops.blendsynth.publish(filepath=spec["out"]))}
    out["worker"] = on_worker(spec["worker_out"])
    out["scene_unchanged"] = _scene() == scene and not scene["result"]
    out.update(_failures(spec))
    out.update(_panel(spec))
    out["unsaved_relative"] = tried(lambda: bpy.ops.blendsynth.publish(filepath="//Hero.usdc"))
    out["plain_relative"] = tried(lambda: bpy.ops.blendsynth.publish(filepath="Hero.usdc"))
    ours.unregister()
    print("BLENDSYNTH_PUBLISH_FOLDER " + json.dumps(out))


if __name__ == "__main__":
    {"collection": collection, "folder": folder}[sys.argv[1]](sys.argv[2])
