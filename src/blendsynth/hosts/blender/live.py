"""Live: the result follows the sculpt while the artist sculpts.

A warm ``Session`` (the training library read once) lives on a worker thread. The main thread
notices the sculpt's points changing (a depsgraph handler marks it, a timer reads it) and hands
the worker the newest points; the worker solves quickly (a warm labelling, expressions blended
directly), then exactly (``Session.solve_exact``: what ``blendsynth synth`` composes), and drops
any answer an edit made since has made stale. Results are applied on the main thread by
``bpy.app.timers`` ticks: points and shape keys set with ``foreach_set``, nothing else; the
worker never touches ``bpy``. In a Blender with no event loop (the ``bpy`` module, tests, farm
scripts), ``wait(timeout)`` does what the timer does until the exact result for the newest
sculpt is in the scene.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
import threading
import time

import bpy
import numpy as np

from ...errors import BlendsynthError
from ...options import SynthOptions
from ...job.session import PREVIEW_TRANSFER, Session
from ...stage.arrays import InbetweenArrays
from ...synthesize import Synthesizer
from . import scene_io
from .settings import set_legend

#: how often the timer looks for results and sculpt changes (s): a stroke's end reaches the
#: worker within one interval, and a tick that finds nothing costs microseconds
TICK_SECONDS = 0.02
#: main-thread time a tick spends applying an answer before it yields to Blender (s): several
#: shape keys of 25k points fit in it (decision 018), so a W1 result (50 keys) is in within a few
#: ticks, and Blender's UI never waits on blendsynth much longer than this
STEP_BUDGET = 0.008
#: how long unregistering waits for a worker in the middle of a solve to end (s)
JOIN_SECONDS = 30.0


@dataclasses.dataclass
class Answer:
    """One solve, as arrays: the neutral (N, 3) and each expression's offsets, world space."""

    generation: int
    exact: bool
    neutral: np.ndarray
    offsets: dict[str, np.ndarray]
    weights: np.ndarray  # (N, K) the composition's weights, for the composition view's colours
    seconds: float
    inbetweens: list = dataclasses.field(default_factory=list)  # (expression, name, weight, (N, 3) offsets)


class Worker:
    """The session and its thread: ``submit`` the newest points, ``take`` the newest answer."""

    def __init__(self, target: str, training: list[str], options: SynthOptions, job):
        self._args = (target, training, options, job)
        self._cond = threading.Condition()
        self._pending: tuple[int, np.ndarray] | None = None
        self._answers: list[Answer] = []
        self.generation = 0
        self.busy = False
        self.error: str | None = None
        self.stopped = False
        self.mesh_paths: list[str] = []
        self.characters: list[str] = []
        self.starts: np.ndarray | None = None
        self._thread = threading.Thread(target=self._run, name="blendsynth-live", daemon=True)
        self._thread.start()

    def submit(self, points: np.ndarray) -> None:
        with self._cond:
            self.generation += 1
            self._pending = (self.generation, points)
            self._cond.notify()

    def take(self) -> Answer | None:
        """The newest answer not yet taken (older ones are dropped), or None."""
        with self._cond:
            if not self._answers:
                return None
            answer = self._answers[-1]
            self._answers.clear()
            return answer

    def idle(self) -> bool:
        with self._cond:
            return self._pending is None and not self.busy and not self._answers

    def join(self, timeout: float) -> None:
        self._thread.join(timeout)

    def stop(self) -> None:
        with self._cond:
            self.stopped = True
            self._cond.notify()

    def _stale(self, generation: int) -> bool:
        with self._cond:
            return self.stopped or generation != self.generation

    def _run(self) -> None:
        target, training, options, job = self._args
        try:
            session = Session(target, training, options, job)
            self.mesh_paths, self.starts = list(session.inputs.mesh_paths), session.inputs.starts
            self.characters = list(session.characters.names)
            while True:
                with self._cond:
                    while self._pending is None and not self.stopped:
                        self._cond.wait()
                    if self.stopped:
                        return
                    generation, points = self._pending
                    self._pending = None
                    self.busy = True
                try:
                    self._solve(session, generation, points, options)
                finally:
                    with self._cond:
                        self.busy = False
        except BlendsynthError as e:
            self.error = str(e)
        except Exception as e:  # noqa: BLE001 - the main thread reports it in one line
            self.error = f"blendsynth live failed: {type(e).__name__}: {e}".splitlines()[0]

    def _solve(self, session: Session, generation: int, points: np.ndarray, options: SynthOptions) -> None:
        first = session.result is None
        for exact in (True,) if first else (False, True):
            if self._stale(generation):
                return
            t = time.perf_counter()
            r = session.solve_exact(points) if exact else session.solve(points)
            quick = options if exact else dataclasses.replace(options, transfer=PREVIEW_TRANSFER)
            synth = Synthesizer(session.characters, r.composition, r.sculpt, quick, cache=session._cache, threads=session.threads)
            offsets, inbetweens = {}, []
            for e in synth.expressions(session.inputs.expressions()):
                offsets[e.name] = np.asarray(e.offsets)
                inbetweens += [(e.name, ib.name, float(ib.weight), np.asarray(ib.offsets)) for ib in e.inbetweens]
            answer = Answer(generation, exact, r.neutral, offsets, np.asarray(r.composition.weights), time.perf_counter() - t, inbetweens)
            with self._cond:
                if generation == self.generation:
                    self._answers.append(answer)


class Live:
    """Live mode on one scene: the worker, the sculpt it follows, the result it updates."""

    def __init__(self, context):
        from .operators import job_request

        s = context.scene.blendsynth
        self.scene = context.scene
        self.folder = tempfile.mkdtemp(prefix="blendsynth-live-")
        req = job_request(context, self.folder)
        self.sculpt = s.sculpt
        self.objects = scene_io.sculpt_objects(s.sculpt)
        self.worker = Worker(req.target, list(req.training), req.options, req.job)
        self.last: np.ndarray | None = None
        self.dirty = True
        self.applied: list[tuple[int, bool, float]] = []  # (generation, exact, seconds after the edit reached the worker)
        self.ticks: list[float] = []  # seconds each main-thread step took (wall clock)
        self.tick_cpu: list[float] = []  # ... of which the main thread ran (its CPU time: what blendsynth's work cost)
        self._submitted: dict[int, float] = {}
        self._applying = None  # (answer, its remaining steps) while an answer is being applied

    # -- main thread -----------------------------------------------------------------------
    def sculpt_points(self, context) -> np.ndarray:
        depsgraph = context.evaluated_depsgraph_get()
        return np.concatenate([scene_io.mesh_arrays(o, depsgraph, shape_keys=False).points for o in self.objects])

    def step(self, context) -> None:
        """What one timer tick does: hand a changed sculpt to the worker, then apply the newest
        answer a few keys at a time (at most ``STEP_BUDGET`` seconds of them a tick)."""
        t, cpu = time.perf_counter(), time.thread_time()
        if self.dirty:
            self.dirty = False
            points = self.sculpt_points(context)
            if self.last is None or not np.array_equal(points, self.last):
                self.last = points
                self.worker.submit(points)
                self._submitted[self.worker.generation] = time.perf_counter()
            self._timed(t, cpu)
            return  # reading the sculpt was this tick's work: applying waits for the next
        answer = self.worker.take()
        if answer is not None:  # newer than what is being applied: start on it
            self._applying = (answer, self._tasks(context, answer))
        while self._applying is not None and time.perf_counter() - t < STEP_BUDGET:
            answer, tasks = self._applying
            if next(tasks, None) is None:
                self._applying = None
                started = self._submitted.get(answer.generation)
                self.applied.append((answer.generation, answer.exact, time.perf_counter() - started if started else 0.0))
        self._timed(t, cpu)

    def _timed(self, t: float, cpu: float) -> None:
        self.ticks.append(time.perf_counter() - t)
        self.tick_cpu.append(time.thread_time() - cpu)

    def _tasks(self, context, answer: Answer):
        """Apply ``answer`` to the result, one mesh's basis or one shape key per step (yields True)."""
        s = context.scene.blendsynth
        meshes = self._result_meshes(context)
        s.result = meshes[0] if len(meshes) == 1 or meshes[0].parent is None else meshes[0].parent
        if [e.name for e in s.legend] != self.worker.characters:
            set_legend(s, self.worker.characters)
        yield True
        for i, obj in enumerate(meshes):
            sl = slice(int(self.worker.starts[i]), int(self.worker.starts[i + 1]))
            inv = np.linalg.inv(np.array(obj.matrix_world))
            neutral = answer.neutral[sl]
            # as the asset has them: a mesh carries the expressions that move it (the teeth no smile)
            moving = {n: o[sl] for n, o in answer.offsets.items() if np.any(o[sl])}
            for name, world in [("Basis", neutral), *((n, neutral + o) for n, o in moving.items())]:
                scene_io.set_key(obj, name, world @ inv[:3, :3].T + inv[:3, 3])
                yield True
            ibs = [InbetweenArrays(e, n, w, o[sl]) for e, n, w, o in answer.inbetweens if e in moving]
            names = {scene_io.INBETWEEN_KEY.format(expression=ib.expression, inbetween=ib.name) for ib in ibs}
            scene_io.keep_keys(obj, {"Basis", *moving, *names})
            yield True
            scene_io.add_inbetweens(obj, ibs)
            yield True
            scene_io.set_character_colours(obj.data, answer.weights[sl])
            yield True

    def _result_meshes(self, context) -> list:
        """The result's mesh objects in the session's mesh order, made from the sculpt's meshes the first time."""
        s = context.scene.blendsynth
        names = [os.path.basename(p) for p in self.worker.mesh_paths]
        if s.result is not None:
            mine = {scene_io.base_name(o.name): o for o in [s.result, *s.result.children_recursive] if o.type == "MESH"}
            found = [mine.get(n) for n in names] if len(mine) > 1 or len(names) > 1 else list(mine.values())
            if len(found) == len(names) and all(
                o is not None and len(o.data.vertices) == len(src.data.vertices) for o, src in zip(found, self.objects)
            ):
                return found
        made = []
        holder = None
        if len(self.objects) > 1:  # several meshes: under an Empty named as a result, each named as its mesh
            holder = bpy.data.objects.new(f"{scene_io.stem(self.sculpt.name)}_blendsynth", None)
            context.scene.collection.objects.link(holder)
        for src, name in zip(self.objects, names):
            label = name if holder is not None else f"{scene_io.stem(src.name)}_blendsynth"
            obj = bpy.data.objects.new(label, src.data.copy())
            if obj.data.shape_keys:
                obj.shape_key_clear()
            context.scene.collection.objects.link(obj)
            obj.parent = holder
            made.append(obj)
        return made

    def close(self) -> None:
        self.worker.stop()
        shutil.rmtree(self.folder, ignore_errors=True)


#: the live state of each scene (by its pointer): one worker per scene at most
_LIVE: dict[int, Live] = {}
#: workers told to stop whose thread may still be in a solve (live turned off): unregister waits for them
_STOPPING: list[Worker] = []


def get(scene) -> Live | None:
    return _LIVE.get(scene.as_pointer())


def _on_depsgraph(scene, depsgraph) -> None:
    live = get(scene)
    if live is None:
        return
    ids = {o.original for o in live.objects} | {o.data.original for o in live.objects}
    if any(u.id.original in ids and (u.is_updated_geometry or u.is_updated_transform) for u in depsgraph.updates):
        live.dirty = True


def _tick():
    for live in list(_LIVE.values()):
        try:
            live.step(bpy.context)
        except Exception:  # noqa: BLE001 - a timer that raises is unregistered by Blender: report, keep going
            live.worker.error = live.worker.error or "blendsynth live: applying a result failed"
    return TICK_SECONDS if _LIVE else None


def enable(context) -> Live:
    disable(context)
    live = Live(context)
    _LIVE[context.scene.as_pointer()] = live
    if _on_depsgraph not in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.append(_on_depsgraph)
    if not bpy.app.timers.is_registered(_tick):
        bpy.app.timers.register(_tick, first_interval=TICK_SECONDS)
    return live


def disable(context) -> None:
    """Stop following the sculpt: the result keeps the last answer applied."""
    live = _LIVE.pop(context.scene.as_pointer(), None)
    if live is not None:
        live.close()  # the worker ends when its solve returns; unregister waits for it (disable_all)
        _STOPPING.append(live.worker)
    if not _LIVE:
        if _on_depsgraph in bpy.app.handlers.depsgraph_update_post:
            bpy.app.handlers.depsgraph_update_post.remove(_on_depsgraph)
        if bpy.app.timers.is_registered(_tick):
            bpy.app.timers.unregister(_tick)


def disable_all() -> None:
    """Stop every scene's live mode and let the workers end (unregister: Blender is unloading
    the add-on, so a worker still in a solve is waited for, up to ``JOIN_SECONDS``)."""
    for live in list(_LIVE.values()):
        live.close()
        _STOPPING.append(live.worker)
    _LIVE.clear()
    while _STOPPING:
        _STOPPING.pop().join(JOIN_SECONDS)
    if _on_depsgraph in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(_on_depsgraph)
    if bpy.app.timers.is_registered(_tick):
        bpy.app.timers.unregister(_tick)


def wait(timeout: float, context=None) -> bool:
    """Do the timer's work until the exact answer for the newest sculpt is applied (True) or
    ``timeout`` seconds pass (False): for Blender without an event loop. Raises the worker's
    error, one line, if it failed."""
    context = context or bpy.context
    live = get(context.scene)
    if live is None:
        raise BlendsynthError("live is off: turn it on (bpy.ops.blendsynth.live(enable=True)) before waiting for it")
    live.dirty = True  # without an event loop no handler runs: look at the sculpt each time
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        live.step(context)
        if live.worker.error:
            raise BlendsynthError(live.worker.error)
        done = live.applied and live.applied[-1][0] == live.worker.generation and live.applied[-1][1]
        if done and live.worker.idle():
            return True
        time.sleep(0.005)
    return False
