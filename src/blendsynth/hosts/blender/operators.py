"""``bpy.ops.blendsynth.synthesize()`` and ``publish(filepath=...)``: the command line's job, run on the scene's sculpt.

The sculpt (and a training collection) are written as character stages into a temporary
folder (``scene_io``), the job is ``pipeline.synth_stages`` (what ``blendsynth synth`` runs) with the panel's
options, and the result comes back through Blender's USD importer into ``scene.blendsynth.result``
(``scene_io``). A failure is one line in Blender's report area, never a traceback. From the panel
both run the job on a worker thread (``OnWorkerThread``, ``BackgroundJob``: the step in the status
bar, Esc sets the job's ``Cancel`` token); from a script, here to its end.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
import threading
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import bpy

from ...errors import BlendsynthError, InputError
from ...log import LOGGER
from ...job import Cancel, Cancelled, JobReport, SynthRequest, synth_stages
from ...outputs import WrittenInPlace
from ...stage.arrays import read_inbetweens
from ...stage.files import open_stage
from ...stage.library import written_by_blendsynth
from ...stage.tokens import PROVENANCE_KEY
from . import live, scene_io
from .request import job_request, result_name
from .settings import set_legend
from .words import artist_line


class Progress:
    """The job's progress (``progress(stage, fraction)``) in Blender's status bar, 0..100 by step."""

    STEPS = ("read", "compose", "synthesize", "write")

    def __init__(self, wm: bpy.types.WindowManager | None):
        self.wm = wm
        if wm is not None:
            wm.progress_begin(0, 100)

    def __call__(self, stage: str, fraction: float) -> None:
        if self.wm is None:
            return
        step = next((i for i, s in enumerate(self.STEPS) if stage.startswith(s)), 0)
        self.wm.progress_update(int(100 * (step + min(max(fraction, 0.0), 1.0)) / len(self.STEPS)))

    def end(self) -> None:
        if self.wm is not None:
            self.wm.progress_end()


def bring_in(context: bpy.types.Context, req: SynthRequest, report: JobReport | None = None) -> bpy.types.Object:
    """The job's result into ``scene.blendsynth.result`` (in place when it can be), its
    characters into the legend (the job's ``report``); the object. The artist's mode, active
    object and selection are as they were after (a result in Edit Mode is updated out of it)."""
    s = context.scene.blendsynth
    with scene_io.artists_view(context, [s.result, *s.result.children_recursive] if s.result is not None else []):
        result = scene_io.bring_in_result(context, req.output, s.result)
        if result is not s.result:
            result.name = result_name(s.sculpt)
            scene_io.name_parts(result)
        s.result = result
        inbetweens = read_inbetweens(req.output)  # Blender's importer drops them
        meshes = scene_io.result_meshes(result)
        for obj in meshes:
            found = inbetweens.get(scene_io.part_of(obj)) or (next(iter(inbetweens.values())) if len(meshes) == 1 and inbetweens else [])
            scene_io.add_inbetweens(obj, found)
    if report is not None:
        set_legend(s, report.characters)
    return result


def synthesize(context: bpy.types.Context) -> tuple[bpy.types.Object, JobReport]:
    """Run the job here and bring the result in; (the result object, the job's report)."""
    folder = tempfile.mkdtemp(prefix="blendsynth-")
    progress = Progress(context.window_manager)
    try:
        scene_io.flush_edit_mode(context.view_layer.objects)  # the sculpt's Edit Mode edits are read, Edit Mode kept
        req = job_request(context, folder)
        report = synth_stages(req, progress)
        return bring_in(context, req, report), report
    finally:
        progress.end()
        shutil.rmtree(folder, ignore_errors=True)


class BackgroundJob:
    """A job on a worker thread (it never touches ``bpy``): its progress, and its report or error.
    ``cancel()`` sets the job's ``Cancel`` token: it stops at its next step, and its outputs never appear."""

    def __init__(self, req: SynthRequest):
        self.req = req
        self.stage, self.fraction = "read", 0.0
        self.report: JobReport | None = None
        self.error: BaseException | None = None
        self.token = Cancel()
        self._thread = threading.Thread(target=self._run, name="blendsynth-job", daemon=True)
        self._thread.start()

    def _progress(self, stage: str, fraction: float) -> None:
        self.stage, self.fraction = stage, fraction

    def _run(self) -> None:
        try:
            self.report = synth_stages(self.req, self._progress, self.token)
        except BaseException as e:  # noqa: BLE001 - handed to the main thread, which reports it in one line
            self.error = e

    def cancel(self) -> None:
        self.token.cancel()

    @property
    def done(self) -> bool:
        return not self._thread.is_alive()

    def outcome(self) -> JobReport:
        """The ended job's report, or its error raised."""
        if self.error is not None:
            raise self.error
        if self.report is None:  # a job that ended without an error ended with its report
            raise RuntimeError("the job ended with neither a result nor an error")
        return self.report


def one_line(error: BaseException) -> str:
    """What Blender's report area shows for a failure: blendsynth's own message, or the
    exception's type and text for anything else (the traceback goes to the log at debug level),
    in the artist's words (``words.artist_line``: the objects chosen, the panel's labels)."""
    settings = getattr(getattr(bpy.context, "scene", None), "blendsynth", None)
    if isinstance(error, BlendsynthError):
        return artist_line(str(error), settings)
    LOGGER.debug("blendsynth in Blender failed:\n%s", "".join(traceback.format_exception(error)))
    return artist_line(f"blendsynth failed: {type(error).__name__}: {error}".splitlines()[0], settings)


#: what a published asset ``NAME.usdc`` has beside it: the sculpt it was made for and the recipe
#: that reproduces it (``blendsynth convert NAME.recipe.usda`` on the farm)
PUBLISHED_SCULPT = "{stem}.sculpt.usdc"
PUBLISHED_RECIPE = "{stem}.recipe.usda"


def publish_output(filepath: str) -> str:
    """The absolute path of the asset ``filepath`` names, or one InputError line: not a USD name, or a
    path relative to a .blend file that is not saved (``//``) or to nothing Blender shows (the process's
    working directory, which the artist never chose)."""
    if not filepath.strip():
        raise InputError("no file to publish to: give the path of the USD asset to write (Hero.usdc, say)")
    if not filepath.lower().endswith((".usd", ".usda", ".usdc")):
        raise InputError(f"{filepath}: publish writes a USD file; name it .usd, .usda or .usdc")
    if filepath.startswith("//") and not bpy.data.filepath:
        raise InputError(f"{filepath}: relative to the .blend file, which is not saved yet; save the file or give an absolute path")
    output = bpy.path.abspath(filepath)
    if not os.path.isabs(output):
        raise InputError(f"{filepath}: a relative path; give an absolute path, or one relative to the saved .blend file (//)")
    return os.path.normpath(output)


@dataclass(kw_only=True)
class Publishing:
    """A publish begun on the main thread (``start_publish``): the asset's path, the job (its sculpt
    stage and a collection's characters written beside it) and those host-written files with what
    they replaced set aside (``outputs.WrittenInPlace``: ``end_publish`` keeps or restores them)."""

    output: str
    req: SynthRequest
    placed: WrittenInPlace

    def abandon(self) -> None:
        """The folder as it was (the files placed removed, what they replaced back), the publish ended."""
        try:
            self.placed.restore()
        finally:
            PUBLISHING.discard(_publish_key(self.output))


#: the publishes running now (``_publish_key``): a second one of the same asset (the panel's Publish
#: pressed again while the first runs) would set aside the files the first one's job is reading
PUBLISHING: set[str] = set()


def _publish_key(output: str) -> str:
    """What two publishes of one asset share: its folder and stem (``Hero.usda`` and ``Hero.usdc``
    write the same ``Hero.sculpt.usdc``)."""
    return os.path.splitext(os.path.realpath(output))[0]


def start_publish(context: bpy.types.Context, filepath: str) -> Publishing:
    """The publish of the scene's job to ``filepath``, begun: checked, what the sculpt stage and the
    training folder beside it would replace set aside, those written (``bpy``: the main thread)."""
    output = publish_output(filepath)
    if _publish_key(output) in PUBLISHING:
        raise InputError(f"{output} is being published already; wait for it to finish, or press Esc to cancel it")
    folder, stem = os.path.dirname(output), os.path.splitext(os.path.basename(output))[0]
    s = context.scene.blendsynth
    refuse_publish_path(s, output, [PUBLISHED_SCULPT.format(stem=stem), PUBLISHED_RECIPE.format(stem=stem)])
    sculpt, training = os.path.join(folder, PUBLISHED_SCULPT.format(stem=stem)), os.path.join(folder, f"{stem}.training")
    recipe = os.path.join(folder, PUBLISHED_RECIPE.format(stem=stem))
    refuse_replacing(output, {sculpt: "a sculpt", recipe: "a recipe"}, training if s.training_collection is not None else None)
    placed = WrittenInPlace([sculpt, *([training] if s.training_collection is not None else [])])
    try:
        scene_io.flush_edit_mode(context.view_layer.objects)  # the sculpt's Edit Mode edits are published, Edit Mode kept
        req = job_request(context, folder, output, os.path.join(folder, PUBLISHED_RECIPE.format(stem=stem)), prefix=f"{stem}.")
    except BaseException:
        placed.restore()
        raise
    PUBLISHING.add(_publish_key(output))
    return Publishing(output=output, req=req, placed=placed)


def end_publish(publishing: Publishing, job: Callable[[], JobReport]) -> JobReport:
    """The publish's job (``job()``: its report, or its error raised), then the files it placed kept;
    on any failure (a cancel among them) the folder exactly as it was, and the error raised."""
    try:
        report = job()
    except BaseException:
        publishing.abandon()
        raise
    try:
        publishing.placed.commit()
    finally:
        PUBLISHING.discard(_publish_key(publishing.output))
    return report


def publish(context: bpy.types.Context, filepath: str) -> tuple[str, JobReport]:
    """Write the asset to ``filepath`` through the command line's job, here, with its sculpt stage and
    its recipe stage beside it (a collection's characters in ``<stem>.training/``); (path, report).
    On failure the files this wrote are gone and any they replaced are back."""
    publishing = start_publish(context, filepath)
    progress = Progress(context.window_manager)
    try:
        return publishing.output, end_publish(publishing, lambda: synth_stages(publishing.req, progress))
    finally:
        progress.end()


def refuse_publish_path(s: bpy.types.PropertyGroup, output: str, side: list[str]) -> None:
    """An InputError when publishing to ``output`` (with its ``side`` files beside it) would write
    into the training folder (the library would train on the asset next time) or replace one of
    its training characters."""
    if s.training_collection is not None or not s.training_dir:
        return
    library = os.path.realpath(bpy.path.abspath(s.training_dir))
    written = [os.path.realpath(p) for p in [output, *(os.path.join(os.path.dirname(output), f) for f in side)]]
    if os.path.commonpath([library, written[0]]) == library:
        raise InputError(f"{output} is inside the training folder {library}: the library would train on it next time; publish elsewhere")
    training = {os.path.realpath(p) for p in scene_io.training_files(s.training_dir)}
    clash = next((p for p in written if p in training), None)
    if clash is not None:
        raise InputError(f"{output}: publishing would replace the training character {clash}; publish elsewhere")


def refuse_replacing(output: str, beside: Mapping[str, str], training: str | None = None) -> None:
    """An InputError when publishing would replace a file blendsynth did not publish: ``output`` when
    it is there and is no asset of blendsynth's (the sculpt's own file, say), a file ``beside`` it
    (each with its kind: "a sculpt", "a recipe", ``stage.library.written_by_blendsynth``) unless it is
    of that kind and ``output`` is the asset it was published with, and a collection's ``training``
    folder (``NAME.training``) unless it holds only the characters' ``.usdc`` files and is as well."""
    why = "and publishing would replace it; publish under another name, or move the file away"
    republish, wrote = _published(output)
    if os.path.lexists(output) and not republish:
        raise InputError(f"{output} is there and is not an asset blendsynth published (the sculpt's own file, or yours?), {why}")
    with_it = f"with {os.path.basename(output)}"
    for path, kind in beside.items():
        if os.path.lexists(path) and not (republish and _written_as(path) == kind):
            raise InputError(f"{path} is there and is not {kind} blendsynth published {with_it}, {why}")
    if training is None or not os.path.lexists(training):
        return
    if not republish or not os.path.isdir(training) or os.path.islink(training):
        raise InputError(f"{training} is there and is not the characters' folder blendsynth published {with_it}, {why}")
    foreign = sorted(e.name for e in os.scandir(training) if not (e.is_file(follow_symlinks=False) and os.path.normpath(e.path) in wrote))
    if foreign:
        raise InputError(
            f"{training} holds {foreign[0]!r}, which Publish did not write, and publishing replaces that folder; "
            "move your files out of it, or publish under another name"
        )


def _published(output: str) -> tuple[bool, set[str]]:
    """Whether ``output`` is an asset blendsynth published (its marks, ``stage.library.written_by_blendsynth``),
    and the training files its provenance names (relative to its folder: a collection's characters in
    ``NAME.training/``), from one opening of it; (False, empty) when it is none or unread."""
    if not os.path.isfile(output):
        return False, set()
    try:
        stage = open_stage(output)  # held: a layer outlives no stage of it
        if written_by_blendsynth(output, stage) != "an asset":
            return False, set()
        provenance = stage.GetRootLayer().customLayerData.get(PROVENANCE_KEY, {})
    except BlendsynthError:
        return False, set()
    training = provenance.get("inputs", {}).get("training", [])
    return True, {os.path.normpath(os.path.join(os.path.dirname(output), str(t))) for t in training}


def _written_as(path: str) -> str | None:
    """What blendsynth file ``path`` is by its marks (``stage.library.written_by_blendsynth``), or None
    (none there, no USD file USD opens, or unmarked)."""
    if not os.path.isfile(path):
        return None
    try:
        return written_by_blendsynth(path, open_stage(path))
    except BlendsynthError:
        return None


#: how the job's notes start (``log.say_report``): INFO records that say something of the job, not progress
NOTE = "note: "


class Warned(logging.Handler):
    """The warnings and notes blendsynth logs (``LOGGER``) while it is installed (``with Warned(operator):``),
    each one line in the operator's report area (a training mesh left out, a set size above the
    characters there are): what the command line prints of the job, without its progress."""

    def __init__(self, operator: bpy.types.Operator):
        super().__init__(logging.INFO)
        self.operator = operator

    def emit(self, record: logging.LogRecord) -> None:
        line = record.getMessage()
        if record.levelno >= logging.WARNING:
            self.operator.report({"WARNING"}, _in_artists_words(line))
        elif line.startswith(NOTE):
            self.operator.report({"INFO"}, _in_artists_words(line))

    def __enter__(self) -> Warned:
        self._level = LOGGER.level
        if LOGGER.getEffectiveLevel() > logging.INFO:  # Blender's root logger passes warnings only
            LOGGER.setLevel(logging.INFO)
        LOGGER.addHandler(self)
        return self

    def __exit__(self, *exc: object) -> None:
        LOGGER.removeHandler(self)
        LOGGER.setLevel(self._level)


def said(operator: bpy.types.Operator, report: JobReport | None) -> None:
    """The notes and warnings of a job that ran on a worker thread (no ``Warned`` there), each one
    line in the operator's report area, as ``Warned`` reports them from a job run here."""
    for n in report.notes if report is not None else ():
        operator.report({"INFO"}, _in_artists_words(NOTE + n))
    for w in report.warnings if report is not None else ():
        operator.report({"WARNING"}, _in_artists_words(w))


def _in_artists_words(line: str) -> str:
    return artist_line(line, getattr(getattr(bpy.context, "scene", None), "blendsynth", None))


def reported(operator: bpy.types.Operator, work: Callable[[], str]) -> set[str]:
    """Run ``work()`` (which returns the line to report) for an operator: its line in Blender's
    report area and FINISHED, or the failure's one line and CANCELLED; its warnings (``Warned``) before."""
    try:
        with Warned(operator):
            line = work()
    except Exception as e:  # noqa: BLE001 - every failure is one line in the report area
        operator.report({"ERROR"}, one_line(e))
        return {"CANCELLED"}
    operator.report({"INFO"}, line)
    return {"FINISHED"}


class OnWorkerThread:
    """What Synthesize and Publish share from the panel: the job on a worker thread (``BackgroundJob``),
    Blender responsive, the step in the status bar, Esc cancelling it (the job's ``Cancel`` token:
    nothing written)."""

    #: how often the running job's progress is shown and its end looked for (s)
    POLL_SECONDS = 0.1

    def run_on_worker(
        self,
        context: bpy.types.Context,
        begin: Callable[[], BackgroundJob],
        end: Callable[[bpy.types.Context, BackgroundJob], str],
        clean: Callable[[], None],
    ) -> set[str]:
        """``begin()`` starts the job (its ``bpy`` work first, here on the main thread) and the modal
        handler polls it; ``end(context, job)`` (the main thread, with the modal's context: Blender's
        are never kept) takes the ended job and returns the line to report, or raises its one-line
        error; ``clean()`` runs last, whatever happened. CANCELLED with the one line if it cannot start."""
        self._end, self._clean = end, clean
        try:
            with Warned(self):  # what blendsynth warns of while the job starts (a mesh left out): one line each
                self._job = begin()
        except Exception as e:  # noqa: BLE001 - every failure is one line in the report area
            clean()
            self.report({"ERROR"}, one_line(e))  # type: ignore[attr-defined]  # (bpy.types.Operator's)
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(self.POLL_SECONDS, window=context.window)
        self._progress = Progress(wm)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        job = self._job
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel()
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if not job.done:
            self._progress(job.stage, job.fraction)
            context.workspace.status_text_set(f"blendsynth: {job.stage} (Esc cancels)")
            return {"PASS_THROUGH"}
        context.window_manager.event_timer_remove(self._timer)
        self._progress.end()
        context.workspace.status_text_set(None)
        try:
            line = self._end(context, job)
        except Exception as e:  # noqa: BLE001
            self.report({"WARNING" if isinstance(e, Cancelled) else "ERROR"}, one_line(e))  # type: ignore[attr-defined]
            return {"CANCELLED"}
        finally:
            self._clean()
        said(self, job.report)
        self.report({"INFO"}, line)  # type: ignore[attr-defined]
        return {"FINISHED"}


def _published_line(path: str, report: JobReport) -> str:
    """What Publish says it wrote: the asset, and beside it (by name) the sculpt, the recipe, a
    collection's training characters and the skin textures' folder, as the folder now holds them."""
    folder, stem = os.path.dirname(path), os.path.splitext(os.path.basename(path))[0]
    beside = [PUBLISHED_SCULPT.format(stem=stem)]
    beside += [f"{stem}.training/"] if os.path.isdir(os.path.join(folder, f"{stem}.training")) else []
    for f in report.written.files:
        rel = os.path.relpath(f, folder).replace(os.sep, "/")
        name = rel.split("/")[0] + ("/" if "/" in rel else "")
        if name != os.path.basename(path) and name not in beside and not rel.startswith(".."):
            beside.append(name)
    listed = f"{', '.join(beside[:-1])} and {beside[-1]}" if len(beside) > 1 else beside[0]
    return f"published {path} ({len(report.expressions)} expressions) with {listed} beside it"


class BLENDSYNTH_OT_publish(OnWorkerThread, bpy.types.Operator):
    """Publish the character for the pipeline: its USD asset, with the sculpt and the recipe that makes it again beside it"""

    bl_idname = "blendsynth.publish"
    bl_label = "Publish"
    # not an undo step: Publish writes files and changes nothing in the scene (decision 022)
    bl_options = {"REGISTER"}

    filepath: bpy.props.StringProperty(name="File", description="The USD asset to write", subtype="FILE_PATH")  # type: ignore[valid-type]  # a Blender property (an annotation that is a call)
    filter_glob: bpy.props.StringProperty(default="*.usd;*.usda;*.usdc", options={"HIDDEN"})  # type: ignore[valid-type]  # a Blender property (an annotation that is a call)
    #: set by invoke (the panel's file browser): the job runs on a worker thread; a script's call runs it to its end
    on_worker: bpy.props.BoolProperty(default=False, options={"HIDDEN", "SKIP_SAVE"})  # type: ignore[valid-type]  # a Blender property (an annotation that is a call)

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        self.on_worker = True
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        """From a script: the job runs here, to its end; after the panel's file browser: on a worker thread."""
        if not self.on_worker:
            return reported(self, lambda: _published_line(*publish(context, self.filepath)))

        def begin() -> BackgroundJob:
            self._publishing = start_publish(context, self.filepath)
            try:
                return BackgroundJob(self._publishing.req)
            except BaseException:
                self._publishing.abandon()
                raise

        def end(_: bpy.types.Context, job: BackgroundJob) -> str:
            return _published_line(self._publishing.output, end_publish(self._publishing, job.outcome))

        return self.run_on_worker(context, begin, end, lambda: None)


def _synthesized_line(result, report: JobReport) -> str:
    return f"{result.name}: {len(report.expressions)} expressions from {', '.join(report.characters)}"


class BLENDSYNTH_OT_synthesize(OnWorkerThread, bpy.types.Operator):
    """Synthesize a character for the sculpt from the training library"""

    bl_idname = "blendsynth.synthesize"
    bl_label = "Synthesize"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        """From a script (and without an event loop): the job runs here, to its end."""
        return reported(self, lambda: _synthesized_line(*synthesize(context)))

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        """From the panel: the job runs on a worker thread, Blender stays responsive, the status
        bar shows its step, and Esc cancels it."""
        folder = tempfile.mkdtemp(prefix="blendsynth-")

        def end(now: bpy.types.Context, job: BackgroundJob) -> str:
            report = job.outcome()
            return _synthesized_line(bring_in(now, job.req, report), report)

        def begin() -> BackgroundJob:
            scene_io.flush_edit_mode(context.view_layer.objects)  # the sculpt's Edit Mode edits are read, Edit Mode kept
            return BackgroundJob(job_request(context, folder))

        return self.run_on_worker(context, begin, end, lambda: shutil.rmtree(folder, ignore_errors=True))


class BLENDSYNTH_OT_live(bpy.types.Operator):
    """Follow the sculpt: re-solve on a worker thread after every edit, a quick result then the exact one"""

    bl_idname = "blendsynth.live"
    bl_label = "Live"
    bl_options = {"REGISTER", "UNDO"}  # live off: the result as live left it is an undo step

    enable: bpy.props.BoolProperty(name="Enable", description="Turn live on (off: the result keeps the last answer)", default=True)  # type: ignore[valid-type]  # a Blender property (an annotation that is a call)

    def execute(self, context: bpy.types.Context) -> set[str]:
        def work():
            if self.enable:
                live.enable(context)
                return "blendsynth live on"
            exact = live.disable(context)
            if exact is None:
                return "blendsynth live was off"
            return "blendsynth live off: " + (
                "the result is the exact one for the sculpt" if exact else "the result is a quick answer; Synthesize for the exact one"
            )

        return reported(self, work)


class BLENDSYNTH_OT_show_composition(bpy.types.Operator):
    """Colour the result by the characters it was made from (the legend's colours), or by its residual"""

    bl_idname = "blendsynth.show_composition"
    bl_label = "Show composition"
    bl_options = {"REGISTER", "UNDO"}

    mode: bpy.props.EnumProperty(  # type: ignore[valid-type]  # a Blender property (an annotation that is a call)
        name="Show",
        items=[
            ("CHARACTERS", "Characters", "Each vertex in its characters' colours, mixed by their weights"),
            ("RESIDUAL", "Residual", "How far the composition is from the sculpt there (dark blue: close, yellow: far)"),
        ],
        default="CHARACTERS",
    )

    def execute(self, context: bpy.types.Context) -> set[str]:
        def work():
            for obj in scene_io.result_meshes(context.scene.blendsynth.result):
                scene_io.show_colours(obj.data, self.mode)
            return f"showing the result's {self.mode.lower()}"

        done = reported(self, work)
        if done != {"FINISHED"}:
            return done
        for area in context.screen.areas if context.screen else ():
            for space in area.spaces:
                if space.type == "VIEW_3D":
                    space.shading.type = "SOLID"
                    space.shading.color_type = "VERTEX"
        return {"FINISHED"}


CLASSES = (BLENDSYNTH_OT_synthesize, BLENDSYNTH_OT_publish, BLENDSYNTH_OT_live, BLENDSYNTH_OT_show_composition)
