"""Live: the result follows the sculpt while the artist sculpts.

A warm ``Session`` (the training library read once) lives on a worker thread. The main thread
notices the sculpt's points changing (a depsgraph handler marks it, a timer reads it) and hands
the worker the newest points; the worker solves quickly (a warm labelling, expressions blended
directly), then exactly (``Session.solve_exact``: what ``blendsynth synth`` composes), and stops
work an edit made since has made stale (between expressions: a solve itself cannot be
interrupted). The worker also turns each answer into what Blender takes: every mesh's basis,
shape keys, inbetween keys and colours as flat float32 arrays in its object's space. Results are
applied on the main thread by ``bpy.app.timers`` ticks, one array per ``foreach_set`` through
Blender's raw-array paths (``ShapeKey.points``, the ``position`` attribute), at most
``STEP_BUDGET`` a tick; the worker never touches ``bpy``. In a Blender with no event loop (the
``bpy`` module, tests, farm scripts), ``wait(timeout)`` does what the timer does until the exact
result for the newest sculpt is in the scene.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping, Sequence

import bpy
import numpy as np

from ...errors import BlendsynthError, InputError
from ...job.rig import synthesize_rig
from ...job.session import PREVIEW_TRANSFER, Session, SolveResult
from ...options import JobOptions, SynthOptions
from ...stage.arrays import InbetweenArrays
from ...stage.read import character_mesh_names
from . import scene_io
from .request import job_request
from .settings import set_legend

#: how often the timer looks for results and sculpt changes (s): a stroke's end reaches the
#: worker within one interval, and a tick that finds nothing costs microseconds
TICK_SECONDS = 0.02
#: main-thread time a tick spends applying an answer before it yields to Blender (s): a shape key
#: of 25k points goes in whole through ``ShapeKey.points`` (decision 022), so a W1 answer (50 keys)
#: is in within a tick or two, and Blender's UI never waits on blendsynth much longer than this
STEP_BUDGET = 0.008
#: how long unregistering waits for a worker in the middle of a solve to end (s)
JOIN_SECONDS = 30.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class InbetweenKey:
    """One inbetween's shape key, ready to set (``scene_io.add_inbetweens``' key and driver)."""

    expression: str
    key: str  # the key's name: EXPR/INBETWEEN
    weight: float
    knots: tuple[float, ...]  # the weights the driver's ramp turns at
    points: np.ndarray  # (3n,) float32, object space


@dataclasses.dataclass(frozen=True, kw_only=True)
class MeshAnswer:
    """One mesh of an answer in its object's space: flat float32 arrays for ``foreach_set``."""

    basis: np.ndarray  # (3n,)
    keys: Mapping[str, np.ndarray]  # each expression that moves this mesh: its key's (3n,) points
    inbetweens: Sequence[InbetweenKey]
    colours: np.ndarray  # (4n,) RGBA: the composition's weights mixed over the palette
    to_object: np.ndarray  # (4, 4) the world-to-object matrix the arrays were made with


@dataclasses.dataclass(frozen=True, kw_only=True)
class Answer:
    """One solve, every mesh ready to apply."""

    generation: int
    exact: bool
    meshes: Sequence[MeshAnswer]
    seconds: float  # the worker's time for the solve, its expressions and these arrays (wall clock)
    cpu_seconds: float  # the process's CPU time meanwhile (the worker and its pool; the rest of the wall: other processes)
    #: a rigged library's exact answer: each joint's re-placed position (3,), world space, by its
    #: bone's name (the joint path's last name, as Blender's importer names bones); else empty
    joints: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)


def placed_joints(session: Session, solved: SolveResult) -> Mapping[str, np.ndarray]:
    """{bone name: (3,) position} of the joints the job's rig step (``job.rig.synthesize_rig``)
    places for ``solved`` (the world is the result's root space: the result sits at the identity,
    as Synthesize brings it in); empty for an unrigged library."""
    skins = session.inputs.skins
    if not skins:
        return {}
    rig = synthesize_rig(skins, session.characters.neutrals, np.asarray(solved.composition.weights), solved.neutral)
    return {j.rsplit("/", 1)[-1]: rig.bind[i, 3, :3].copy() for i, j in enumerate(rig.joints)}


def mesh_answer(
    neutral: np.ndarray,
    offsets: Mapping[str, np.ndarray],
    inbetweens: Sequence[InbetweenArrays],
    weights: np.ndarray,
    to_object: np.ndarray,
) -> MeshAnswer:
    """One mesh's arrays (world space, (n, 3); ``weights`` (n, K)) in the space of ``to_object`` (4, 4).
    A mesh carries the expressions that move it, as the asset has them (the teeth no smile)."""
    to_object = np.asarray(to_object, dtype=np.float64)
    rot, shift = to_object[:3, :3].T, to_object[:3, 3]
    placed = not np.array_equal(to_object, np.eye(4))  # a result made by live sits at the identity

    def local(world: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(world @ rot + shift if placed else world, dtype=np.float32).ravel()

    moving = {n: o for n, o in offsets.items() if np.any(o)}
    ibs = []
    for expression, group in scene_io.inbetweens_by_expression([ib for ib in inbetweens if ib.expression in moving]).items():
        knots = tuple(scene_io.inbetween_knots(group))
        full = moving[expression]
        for ib in group:
            key = scene_io.INBETWEEN_KEY.format(expression=expression, inbetween=ib.name)
            ibs.append(
                InbetweenKey(
                    expression=expression, key=key, weight=ib.weight, knots=knots, points=local(neutral + ib.offsets - ib.weight * full)
                )
            )
    colours = scene_io.character_colours(weights).ravel()
    return MeshAnswer(
        basis=local(neutral),
        keys={n: local(neutral + o) for n, o in moving.items()},
        inbetweens=tuple(ibs),
        colours=colours,
        to_object=to_object,
    )


class Worker:
    """The session and its thread: ``submit`` the newest points, ``take`` the newest answer."""

    def __init__(self, target: str, training: list[str], options: SynthOptions, job: JobOptions):
        self._args = (target, training, options, job)
        self._cond = threading.Condition()
        self._pending: tuple[int, np.ndarray, Sequence[np.ndarray] | None] | None = None
        self._answers: list[Answer] = []
        self.generation = 0
        self.busy = False
        self.error: str | None = None
        self.stopped = False
        self.mesh_paths: list[str] = []
        self.characters: list[str] = []
        self._thread = threading.Thread(target=self._run, name="blendsynth-live", daemon=True)
        self._thread.start()

    def submit(self, points: np.ndarray, to_object: Sequence[np.ndarray] | None) -> None:
        """The sculpt's newest points (N, 3), world space, and each result mesh's world-to-object
        matrix (None: the result is yet to be made, at the identity)."""
        with self._cond:
            self.generation += 1
            self._pending = (self.generation, points, to_object)
            self._cond.notify()

    def take(self) -> Answer | None:
        """The newest answer not yet taken (older ones are dropped), or None."""
        with self._cond:
            if not self._answers:
                return None
            answer = self._answers[-1]
            self._answers.clear()
            return answer

    def solving(self) -> bool:
        """Points wait to be solved or are being solved (answers may be waiting to be taken)."""
        with self._cond:
            return self._pending is not None or self.busy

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

    def _next(self) -> tuple[int, np.ndarray, Sequence[np.ndarray] | None] | None:
        """Wait for the next points to solve (None: stopped)."""
        with self._cond:
            while self._pending is None and not self.stopped:
                self._cond.wait()
            if self.stopped:
                return None
            pending, self._pending = self._pending, None
            self.busy = True
            return pending

    def _run(self) -> None:
        target, training, options, job = self._args
        try:
            session = Session(target, training, options, job)
            self.mesh_paths = list(session.inputs.mesh_paths)
            self.characters = list(session.characters.names)
            while (pending := self._next()) is not None:
                try:
                    self._solve(session, *pending)
                finally:
                    with self._cond:
                        self.busy = False
        except BlendsynthError as e:
            self.error = str(e)
        except Exception as e:  # noqa: BLE001 - the main thread reports it in one line
            self.error = f"blendsynth live failed: {type(e).__name__}: {e}".splitlines()[0]

    def _solve(self, session: Session, generation: int, points: np.ndarray, to_object: Sequence[np.ndarray] | None) -> None:
        first = session.result is None
        for exact in (True,) if first else (False, True):
            if self._stale(generation):
                return
            t, cpu = time.perf_counter(), time.process_time()
            r = session.solve_exact(points) if exact else session.solve(points)
            offsets, inbetweens = {}, []
            for e in session.expressions(transfer=None if exact else PREVIEW_TRANSFER):
                if self._stale(generation):
                    return  # a newer edit: its solve starts now instead
                offsets[e.name] = np.asarray(e.offsets)
                inbetweens += [
                    InbetweenArrays(expression=e.name, name=ib.name, weight=float(ib.weight), offsets=np.asarray(ib.offsets))
                    for ib in e.inbetweens
                ]
            weights = np.asarray(r.composition.weights)
            meshes = []
            for i in range(len(self.mesh_paths)):
                sl = session.inputs.mesh_slice(i)
                ibs = [
                    InbetweenArrays(expression=ib.expression, name=ib.name, weight=ib.weight, offsets=ib.offsets[sl]) for ib in inbetweens
                ]
                placed = np.eye(4) if to_object is None else to_object[i]
                meshes.append(mesh_answer(r.neutral[sl], {n: o[sl] for n, o in offsets.items()}, ibs, weights[sl], placed))
            joints = placed_joints(session, r) if exact else {}  # the quick answer keeps the bones where they are
            answer = Answer(
                generation=generation,
                exact=exact,
                meshes=tuple(meshes),
                seconds=time.perf_counter() - t,
                cpu_seconds=time.process_time() - cpu,
                joints=joints,
            )
            with self._cond:
                if generation == self.generation:
                    self._answers.append(answer)


def _relocated(flat: np.ndarray, change: np.ndarray) -> np.ndarray:
    """Flat (3n,) points moved by the (4, 4) ``change`` (the result was moved during a solve)."""
    co = flat.reshape(-1, 3).astype(np.float64)
    return np.ascontiguousarray(co @ change[:3, :3].T + change[:3, 3], dtype=np.float32).ravel()


class Live:
    """Live mode on one scene: the worker, the sculpt it follows, the result it updates.
    Blender objects are looked up through ``scene.blendsynth`` each tick, never kept: an undo or
    a rename leaves no stale reference behind."""

    def __init__(self, context: bpy.types.Context):
        s = context.scene.blendsynth
        self.folder = tempfile.mkdtemp(prefix="blendsynth-live-")
        try:
            req = job_request(context, self.folder)
        except BaseException:
            shutil.rmtree(self.folder, ignore_errors=True)
            raise
        self.sculpt_name = s.sculpt.name
        self.parts = set(character_mesh_names(req.target))  # the sculpt's meshes the job reads (request.sculpt_parts)
        self.worker = Worker(req.target, list(req.training), req.options, req.job)
        self.last: np.ndarray | None = None
        self.dirty = True
        self.applied: list[tuple[int, bool, float]] = []  # (generation, exact, seconds after the edit reached the worker)
        self.solves: list[tuple[bool, float, float]] = []  # (exact, the worker's seconds, its process's CPU seconds) of each applied answer
        self.ticks: list[float] = []  # seconds each main-thread step took (wall clock)
        self.tick_cpu: list[float] = []  # ... of which the main thread ran (its CPU time: what blendsynth's work cost)
        self._submitted: dict[int, float] = {}
        self._applying: tuple[Answer, Iterator[bool]] | None = None  # an answer being applied, and its remaining steps

    # -- main thread -----------------------------------------------------------------------
    def sculpt_objects(self, context: bpy.types.Context) -> list[bpy.types.Object]:
        sculpt = context.scene.blendsynth.sculpt
        if sculpt is None:
            raise InputError(f"live: the sculpt {self.sculpt_name!r} is no longer chosen; choose it again and turn live on")
        return scene_io.sculpt_objects(sculpt, self.parts)

    def sculpt_points(self, context: bpy.types.Context) -> np.ndarray:
        depsgraph = context.evaluated_depsgraph_get()
        return np.concatenate([scene_io.shown_points(o, depsgraph) for o in self.sculpt_objects(context)])

    def step(self, context: bpy.types.Context) -> None:
        """What one timer tick does: hand a changed sculpt to the worker, or apply the newest
        answer a few arrays at a time (at most ``STEP_BUDGET`` seconds of them a tick)."""
        t, cpu = time.perf_counter(), time.thread_time()
        try:
            if not (self.dirty and self._read_sculpt(context)):  # reading a changed sculpt is a tick's work
                self._apply(context, t + STEP_BUDGET)
        finally:
            self.ticks.append(time.perf_counter() - t)
            self.tick_cpu.append(time.thread_time() - cpu)

    def _read_sculpt(self, context) -> bool:
        """Submit the sculpt's points if they changed (True)."""
        points = self.sculpt_points(context)
        self.dirty = False  # after the read: a sculpt under a Subdivision or Multires is read through stand-ins the handler sees
        if self.last is not None and np.array_equal(points, self.last):
            return False
        self.last = points
        meshes = self._existing_result(context)
        placements = None if meshes is None else [np.linalg.inv(np.array(o.matrix_world)) for o in meshes]
        self.worker.submit(points, placements)
        self._submitted[self.worker.generation] = time.perf_counter()
        return True

    def _apply(self, context, until: float) -> None:
        answer = self.worker.take()
        if answer is not None:  # newer than what is being applied: start on it
            self._applying = (answer, self._tasks(context, answer))
        while self._applying is not None and time.perf_counter() < until:
            answer, tasks = self._applying
            if next(tasks, None) is None:
                self._applying = None
                started = self._submitted.get(answer.generation)
                self.applied.append((answer.generation, answer.exact, time.perf_counter() - started if started else 0.0))
                self.solves.append((answer.exact, answer.seconds, answer.cpu_seconds))

    def flush(self, context: bpy.types.Context) -> bool:
        """Apply the answer in progress and any newer one the worker has, to the end (live turned
        off: nothing computed is lost); True when the result is the exact answer for the sculpt."""
        self._apply(context, float("inf"))
        last = self.applied[-1] if self.applied else None
        return bool(last and last[1] and last[0] == self.worker.generation)

    def _tasks(self, context, answer: Answer) -> Iterator[bool]:
        """Apply ``answer`` to the result, one array per step (yields True)."""
        s = context.scene.blendsynth
        meshes = self._existing_result(context) or self._make_result(context)
        s.result = meshes[0] if len(meshes) == 1 or meshes[0].parent is None else meshes[0].parent
        if [e.name for e in s.legend] != self.worker.characters:
            set_legend(s, self.worker.characters)
        yield True
        for obj, mesh in zip(meshes, answer.meshes):
            now = np.linalg.inv(np.array(obj.matrix_world))
            moved = not np.allclose(now, mesh.to_object)
            change = now @ np.linalg.inv(mesh.to_object)

            def placed(flat, moved=moved, change=change):
                return _relocated(flat, change) if moved else flat

            scene_io.set_key(obj, "Basis", placed(mesh.basis), update=False)
            yield True
            for name, points in mesh.keys.items():
                scene_io.set_key(obj, name, placed(points), update=False)
                yield True
            scene_io.keep_keys(obj, {"Basis", *mesh.keys, *(ib.key for ib in mesh.inbetweens)})
            for ib in mesh.inbetweens:
                scene_io.set_key(obj, ib.key, placed(ib.points), update=False)
                scene_io.drive_inbetween(obj, ib.expression, ib.key, ib.weight, list(ib.knots))
                yield True
            scene_io.set_character_colours(obj.data, mesh.colours.reshape(-1, 4))
            obj.data.update()
            yield True
        rig = scene_io.our_armature(meshes) if answer.joints else None
        if rig is not None:  # a result live made itself has no armature: Synthesize makes it (never the artist's)
            scene_io.place_bones(context, rig, answer.joints)
            yield True

    def _existing_result(self, context) -> list | None:
        """The result's mesh objects in the session's mesh order, when the result has one of the
        sculpt's topology for each of the session's meshes; else None."""
        s = context.scene.blendsynth
        names = [os.path.basename(p) for p in self.worker.mesh_paths]
        if s.result is None or not names:
            return None
        mine = {scene_io.base_name(o.name): o for o in [s.result, *s.result.children_recursive] if o.type == "MESH"}
        found = [mine.get(n) for n in names] if len(mine) > 1 or len(names) > 1 else list(mine.values())
        sizes = [len(o.data.vertices) for o in self.sculpt_objects(context)]
        if len(found) == len(names) == len(sizes) and all(o is not None and len(o.data.vertices) == n for o, n in zip(found, sizes)):
            return found
        return None

    def _make_result(self, context) -> list:
        """A result made from the sculpt's meshes (at the identity: the answers are in world space)."""
        objects = self.sculpt_objects(context)
        names = [os.path.basename(p) for p in self.worker.mesh_paths]
        made = []
        holder = None
        if len(objects) > 1:  # several meshes: under an Empty named as a result, each named as its mesh
            holder = bpy.data.objects.new(f"{scene_io.stem(self.sculpt_name)}_blendsynth", None)
            context.scene.collection.objects.link(holder)
        for src, name in zip(objects, names):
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


def get(scene: bpy.types.Scene) -> Live | None:
    return _LIVE.get(scene.as_pointer())


def _on_depsgraph(scene, depsgraph) -> None:
    live = get(scene)
    if live is None or scene.blendsynth.sculpt is None:
        return
    sculpt = scene.blendsynth.sculpt
    objects = [sculpt, *sculpt.children_recursive]
    ids = {o.original for o in objects} | {o.data.original for o in objects if o.data is not None}
    if any(u.id.original in ids and (u.is_updated_geometry or u.is_updated_transform) for u in depsgraph.updates):
        live.dirty = True


def _tick():
    for key, live in list(_LIVE.items()):
        try:
            live.step(bpy.context)
        except Exception as e:  # noqa: BLE001 - a timer that raises is unregistered by Blender: stop this scene's live, keep its line
            live.worker.error = live.worker.error or (
                str(e) if isinstance(e, BlendsynthError) else f"blendsynth live: {type(e).__name__}: {e}"
            )
            _stop(key)
    return TICK_SECONDS if _LIVE else None


def _stop(key: int) -> None:
    live = _LIVE.pop(key, None)
    if live is not None:
        live.close()  # the worker ends when its solve returns; unregister waits for it (disable_all)
        _STOPPING.append(live.worker)
        _ERRORS[key] = live.worker.error
    if not _LIVE:
        _unhook()


#: the last error of each scene's live mode that ended (the panel shows it)
_ERRORS: dict[int, str | None] = {}


def error(scene: bpy.types.Scene) -> str | None:
    """The line of the scene's live failure, while on or since it stopped (None: none)."""
    live = get(scene)
    return live.worker.error if live is not None else _ERRORS.get(scene.as_pointer())


def _unhook() -> None:
    if _on_depsgraph in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(_on_depsgraph)
    if bpy.app.timers.is_registered(_tick):
        bpy.app.timers.unregister(_tick)


def enable(context: bpy.types.Context) -> Live:
    disable(context)
    live = Live(context)
    _LIVE[context.scene.as_pointer()] = live
    _ERRORS.pop(context.scene.as_pointer(), None)
    if _on_depsgraph not in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.append(_on_depsgraph)
    if not bpy.app.timers.is_registered(_tick):
        bpy.app.timers.register(_tick, first_interval=TICK_SECONDS)
    return live


def disable(context: bpy.types.Context) -> bool | None:
    """Stop following the sculpt, the answers already computed applied first (nothing is lost);
    True when the result is then the exact answer for the sculpt, None when live was off."""
    live = get(context.scene)
    if live is None:
        return None
    try:
        return live.flush(context)
    finally:
        _stop(context.scene.as_pointer())


@bpy.app.handlers.persistent
def on_load_pre(*_args: str | None) -> None:  # Blender passes the file about to open
    """Another file is opened: every live mode ends (its scenes are about to go), nothing waited for."""
    for key in list(_LIVE):
        _stop(key)


def disable_all() -> None:
    """Stop every scene's live mode and let the workers end (unregister: Blender is unloading
    the add-on, so a worker still in a solve is waited for, up to ``JOIN_SECONDS``)."""
    for key in list(_LIVE):
        _stop(key)
    while _STOPPING:
        _STOPPING.pop().join(JOIN_SECONDS)
    _unhook()


def wait(timeout: float, context: bpy.types.Context | None = None) -> bool:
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
