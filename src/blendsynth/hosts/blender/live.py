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

from ...compose.composer import Composer
from ...errors import BlendsynthError, InputError
from ...job import SynthRequest
from ...job.rig import synthesize_rig
from ...job.session import PREVIEW_TRANSFER, Session, SolveResult
from ...stage.arrays import InbetweenArrays
from ...stage.write import character_identifiers
from . import scene_io
from .request import refuse_result, scene_job
from .settings import panel_options, set_legend

#: how often the timer looks for results and sculpt changes (s): a stroke's end reaches the
#: worker within one interval, and a tick that finds nothing costs microseconds
TICK_SECONDS = 0.02
#: main-thread time a tick spends applying an answer before it yields to Blender (s; one array a
#: tick at least, so an answer always goes in): a shape key
#: of 25k points goes in whole through ``ShapeKey.points`` (decision 022), so a W1 answer (50 keys)
#: is in within a tick or two, and Blender's UI never waits on blendsynth much longer than this
STEP_BUDGET = 0.008
#: how long unregistering waits for a worker in the middle of a solve to end (s)
JOIN_SECONDS = 30.0
#: how long the panel's options, library and sculpt stay as they are before live restarts its
#: session on them (s): a slider dragged restarts it once, where it is let go, not every tick
SETTLE_SECONDS = 0.3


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
    to_object: np.ndarray  # (4, 4) the result-to-object matrix the arrays were made with (``placement``)
    weights: np.ndarray  # (n, K) float32: the composition's weight of each character at each point
    labels: np.ndarray  # (n,) int32: each point's row of the composition's label sets
    residual: np.ndarray  # (n,) float32: how far the composition is from the sculpt at each point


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
    composition: tuple[np.ndarray, np.ndarray, np.ndarray],
    to_object: np.ndarray,
) -> MeshAnswer:
    """One mesh's arrays (world space, (n, 3); ``composition``: its points' weights (n, K), labels
    (n,) and residual (n,)) in the space of ``to_object`` (4, 4). A mesh carries the expressions
    that move it, as the asset has them (the teeth no smile)."""
    weights, labels, residual = composition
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
        weights=np.asarray(weights, dtype=np.float32),
        labels=np.asarray(labels, dtype=np.int32),
        residual=np.asarray(residual, dtype=np.float32),
    )


class Worker:
    """The session of one job request and its thread: ``submit`` the newest points, ``take`` the
    newest answer. The request's ``folder`` (its stages) is removed when the thread ends."""

    def __init__(self, req: SynthRequest, folder: str, generation: int = 0):
        self._args = (req, folder)
        self._cond = threading.Condition()
        self._pending: tuple[int, np.ndarray, Sequence[np.ndarray] | None] | None = None
        self._answers: list[Answer] = []
        self.generation = generation  # a restarted live's worker counts on from its predecessor's
        self.busy = False
        self.error: str | None = None
        self.stopped = False
        self.mesh_paths: list[str] = []
        self.characters: list[str] = []
        self.identifiers: list[str] = []  # the characters' identifiers, as the result's attributes name them
        self._thread = threading.Thread(target=self._run, name="blendsynth-live", daemon=True)
        self._thread.start()

    def submit(self, points: np.ndarray, to_object: Sequence[np.ndarray] | None) -> None:
        """The sculpt's newest points (N, 3), world space, and each result mesh's result-to-object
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
        req, folder = self._args
        try:
            session = Session(req.target, list(req.training), req.options, req.job)
            self.mesh_paths = list(session.inputs.mesh_paths)
            self.characters = list(session.characters.names)
            self.identifiers = character_identifiers(self.characters)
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
        finally:
            shutil.rmtree(folder, ignore_errors=True)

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
            weights, labels = np.asarray(r.composition.weights), np.asarray(r.composition.labels)
            residual = Composer.residual_of(r.composition)
            meshes = []
            for i in range(len(self.mesh_paths)):
                sl = session.inputs.mesh_slice(i)
                ibs = [
                    InbetweenArrays(expression=ib.expression, name=ib.name, weight=ib.weight, offsets=ib.offsets[sl]) for ib in inbetweens
                ]
                placed = np.eye(4) if to_object is None else to_object[i]
                composition = (weights[sl], labels[sl], residual[sl])
                meshes.append(mesh_answer(r.neutral[sl], {n: o[sl] for n, o in offsets.items()}, ibs, composition, placed))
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


def placement(obj: bpy.types.Object, root: bpy.types.Object) -> np.ndarray:
    """(4, 4) from the result's space to mesh object ``obj``'s: an answer is in the space of the
    result's object ``root`` (``scene.blendsynth.result``), as Synthesize brings it in, so the
    result stays where the artist moved it (its object, or the Empty holding its meshes)."""
    return np.linalg.inv(np.array(obj.matrix_world)) @ np.array(root.matrix_world)


def inputs_of(settings: bpy.types.PropertyGroup) -> tuple:
    """What a live session is made from besides the sculpt's points, as the panel has it now: the
    options' values, the library (the folder and its files' names, times and sizes, or the
    collection and its objects) and the sculpt. Live compares it each tick (a few dozen property
    reads and one listing of the folder): a change restarts its session."""
    collection = settings.training_collection
    library = (
        settings.training_dir,
        scene_io.folder_signature(settings.training_dir) if collection is None and settings.training_dir else None,
        None if collection is None else (collection.name, tuple(sorted(o.name for o in collection.all_objects))),
    )
    sculpt = settings.sculpt
    return (tuple(getattr(settings, o.name) for o in _OPTIONS), library, None if sculpt is None else sculpt.name)


#: the panel's options (``settings.panel_options``), read once
_OPTIONS = panel_options()


def refuse_edit_mode(obj: bpy.types.Object) -> None:
    """An InputError when the result's mesh ``obj`` is in Edit Mode: Edit Mode keeps its own copy
    of the mesh (its points cannot be set, and leaving it would put the old ones back)."""
    if obj.mode == "EDIT":
        raise InputError(
            f"live: the result {obj.name!r} is in Edit Mode, where live cannot set its points; leave Edit Mode (Tab) and turn live on again"
        )


class _Gone(Exception):
    """An object an answer was going into is no longer in the scene (deleted or renamed meanwhile)."""


class _Held(Exception):
    """The result's mesh an answer was going into is in Edit Mode (the artist tabbed into it):
    the answer waits, whole, until it leaves Edit Mode (its line: what the panel shows)."""


class Live:
    """Live mode on one scene: the worker, the sculpt it follows, the result it updates.
    No Blender object is kept from one tick to the next: the sculpt and result are looked up
    through ``scene.blendsynth`` and the result's meshes by name at every step, so an undo, a
    rename or a deletion leaves no stale reference behind (a deleted result is made again)."""

    def __init__(self, context: bpy.types.Context):
        result = context.scene.blendsynth.result
        for obj in [result, *result.children_recursive] if result is not None else []:
            refuse_edit_mode(obj)
        self.scene_name = context.scene.name
        self.view_layer = context.view_layer.name
        self.worker = self._new_worker(context, 0)
        self.last: np.ndarray | None = None
        self.dirty = True
        self.restarts = 0  # how often a change of the panel's options, library or sculpt restarted the session
        self.applied: list[tuple[int, bool, float]] = []  # (generation, exact, seconds after the edit reached the worker)
        self.solves: list[tuple[bool, float, float]] = []  # (exact, the worker's seconds, its process's CPU seconds) of each applied answer
        self.ticks: list[float] = []  # seconds each main-thread step took (wall clock)
        self.tick_cpu: list[float] = []  # ... of which the main thread ran (its CPU time: what blendsynth's work cost)
        self._submitted: dict[int, float] = {}
        self._applying: tuple[Answer, Iterator[bool]] | None = None  # an answer being applied, and its remaining steps
        self._context: bpy.types.Context = context  # the context of the step in progress (the answer's steps read it)
        self._changed: tuple[tuple, float] | None = None  # the panel's inputs since they changed, and when they did
        self.held: str | None = None  # why the newest answer waits to go in (the result in Edit Mode), or None

    def _new_worker(self, context: bpy.types.Context, generation: int) -> Worker:
        """A worker for the panel's job as it is now (the sculpt's stage written into a folder of its own)."""
        folder = tempfile.mkdtemp(prefix="blendsynth-live-")
        try:
            req, self.sculpt_parts = scene_job(context, folder)
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        s = context.scene.blendsynth
        self.sculpt_name = s.sculpt.name
        self.inputs = inputs_of(s)
        return Worker(req, folder, generation)

    def _restart(self, context: bpy.types.Context) -> None:
        """The panel's options, library or sculpt changed: a new session of them; the old one's
        work is dropped (its thread ends when its solve returns). A bad value stops live in one line."""
        old = self.worker
        self.worker = self._new_worker(context, old.generation + 1)  # past the old answers: none is this session's
        old.stop()
        _STOPPING.append(old)
        self.restarts += 1
        self.last, self.dirty, self._applying, self._changed = None, True, None, None

    # -- main thread -----------------------------------------------------------------------
    def sculpt_objects(self, context: bpy.types.Context) -> list[bpy.types.Object]:
        sculpt = context.scene.blendsynth.sculpt
        if sculpt is None:
            raise InputError(
                f"live: the sculpt {self.sculpt_name!r} was deleted or is no longer the Sculpt; choose the sculpt and turn live on again"
            )
        objects = [bpy.data.objects.get(name) for name in self.sculpt_parts]
        gone = [name for name, o in zip(self.sculpt_parts, objects) if o is None or context.scene not in o.users_scene]
        if gone:
            raise InputError(f"live: the sculpt's mesh {gone[0]!r} is no longer in the scene; turn live off and on again")
        return objects  # the meshes the job's sculpt has, in its order (looked up by name: none kept across ticks)

    def sculpt_points(self, context: bpy.types.Context) -> np.ndarray:
        """The sculpt's points as the viewport shows them (in Edit Mode too: the evaluated mesh
        has the edit mesh's points, so nothing is written back to the mesh meanwhile)."""
        depsgraph = context.evaluated_depsgraph_get()
        return np.concatenate([scene_io.shown_points(o, depsgraph) for o in self.sculpt_objects(context)])

    def step(self, context: bpy.types.Context) -> None:
        """What one timer tick does: restart the session when the panel changed, hand a changed
        sculpt to the worker, or apply the newest answer a few arrays at a time (at most
        ``STEP_BUDGET`` seconds of them a tick)."""
        t, cpu = time.perf_counter(), time.thread_time()
        self._context = context
        try:
            if self._settled(context, t):
                self._restart(context)
            elif not (self.dirty and self._read_sculpt(context)):  # reading a changed sculpt is a tick's work
                self._apply(context, t + STEP_BUDGET)
        finally:
            self.ticks.append(time.perf_counter() - t)
            self.tick_cpu.append(time.thread_time() - cpu)

    def _settled(self, context: bpy.types.Context, now: float) -> bool:
        """The panel's inputs differ from the session's and have stayed as they are for
        ``SETTLE_SECONDS`` (meanwhile the session goes on answering)."""
        inputs = inputs_of(context.scene.blendsynth)
        if inputs == self.inputs:
            self._changed = None
            return False
        if self._changed is None or self._changed[0] != inputs:
            self._changed = (inputs, now)
        return now - self._changed[1] >= SETTLE_SECONDS

    def _read_sculpt(self, context) -> bool:
        """Submit the sculpt's points if they changed (True)."""
        points = self.sculpt_points(context)
        self.dirty = False  # after the read: a sculpt under a Subdivision or Multires is read through stand-ins the handler sees
        if self.last is not None and np.array_equal(points, self.last):
            return False
        self.last = points
        meshes = self._existing_result(context)
        placements = None if meshes is None else [placement(o, context.scene.blendsynth.result) for o in meshes]
        self.worker.submit(points, placements)
        self._submitted[self.worker.generation] = time.perf_counter()
        return True

    def current(self, context: bpy.types.Context) -> bool:
        """The session is of the panel's options, library and sculpt as they are now."""
        return inputs_of(context.scene.blendsynth) == self.inputs

    def _apply(self, context, until: float) -> None:
        self._context = context
        answer = self.worker.take()
        if answer is not None:  # newer than what is being applied: start on it
            self._applying = (answer, self._tasks(answer))
        again = False
        self.held = None
        while self._applying is not None:  # one array at least, more while the tick's budget lasts
            answer, tasks = self._applying
            try:
                more = next(tasks, None) is not None
            except _Held as held:  # the whole answer again at a later tick, once the result has left Edit Mode
                self.held, self._applying = str(held), (answer, self._tasks(answer))
                break
            except _Gone as gone:  # the result went while the answer went in: all of it again, into a result made anew if need be
                if again:  # ... and it went again at once: the result's meshes are not all in this scene
                    raise InputError(
                        f"live: the result's mesh {gone} is not in the scene {context.scene.name!r}; "
                        "clear the Result field (live makes a new one) or link the mesh to the scene"
                    ) from None
                again, self._applying = True, (answer, self._tasks(answer))
                continue
            if not more:
                self._applying = None
                started = self._submitted.get(answer.generation)
                self.applied.append((answer.generation, answer.exact, time.perf_counter() - started if started else 0.0))
                self.solves.append((answer.exact, answer.seconds, answer.cpu_seconds))
            if time.perf_counter() >= until:
                break

    def flush(self, context: bpy.types.Context) -> bool:
        """Apply the answer in progress and any newer one the worker has, to the end (live turned
        off: nothing computed is lost); True when the result is the exact answer for the sculpt
        and the panel as they are (no change of an option, the library or the sculpt waits to be
        taken). An InputError when the result is in Edit Mode, where the answer cannot go in."""
        self._apply(context, float("inf"))
        if self.held is not None:
            raise InputError(self.held.split(";")[0] + "; leave Edit Mode (Tab) and turn live off again")
        last = self.applied[-1] if self.applied else None
        return bool(last and last[1] and last[0] == self.worker.generation and self.current(context))

    def _mesh(self, name: str) -> bpy.types.Object:
        """The result's mesh object ``name`` of the step's scene, now; ``_Gone`` when it is not
        there, ``_Held`` when it is in Edit Mode (which keeps its own copy of the mesh: points set
        meanwhile would be lost when it leaves)."""
        obj = self._context.scene.objects.get(name)
        if obj is None or obj.type != "MESH":
            raise _Gone(repr(name))
        if obj.mode == "EDIT":
            raise _Held(
                f"live: the result {obj.name!r} is in Edit Mode, where live cannot set its points; its newest answer goes in when it leaves Edit Mode (Tab)"
            )
        return obj

    def _tasks(self, answer: Answer) -> Iterator[bool]:
        """Apply ``answer`` to the result, one array per step (yields True). Every step looks the
        result's objects up again (``_mesh``): between steps Blender runs, and the artist with it."""
        context = self._context
        meshes = self._existing_result(context)
        if meshes is not None:  # the Result field may have changed since live began: never into the sculpt, a
            refuse_result(context.scene.blendsynth)  # training character or a mesh another object shares
        else:
            meshes = self._make_result(context)
        names = [o.name for o in meshes]
        for name in names:
            self._mesh(name)  # the Edit Mode refusal before anything is set
        s = context.scene.blendsynth
        s.result = meshes[0] if len(meshes) == 1 or meshes[0].parent is None else meshes[0].parent
        if [e.name for e in s.legend] != self.worker.characters:
            set_legend(s, self.worker.characters)
        del meshes
        yield True
        for name, mesh in zip(names, answer.meshes):
            now = placement(self._mesh(name), context.scene.blendsynth.result)
            moved = not np.allclose(now, mesh.to_object)
            change = now @ np.linalg.inv(mesh.to_object)

            def placed(flat, moved=moved, change=change):
                return _relocated(flat, change) if moved else flat

            scene_io.set_key(self._mesh(name), "Basis", placed(mesh.basis), update=False)
            yield True
            for key, points in mesh.keys.items():
                scene_io.set_key(self._mesh(name), key, placed(points), update=False)
                yield True
            scene_io.keep_keys(self._mesh(name), {"Basis", *mesh.keys, *(ib.key for ib in mesh.inbetweens)})
            for ib in mesh.inbetweens:
                obj = self._mesh(name)
                scene_io.set_key(obj, ib.key, placed(ib.points), update=False)
                scene_io.drive_inbetween(obj, ib.expression, ib.key, ib.weight, list(ib.knots))
                yield True
            data = self._mesh(name).data
            scene_io.set_character_colours(data, mesh.colours.reshape(-1, 4))
            scene_io.set_composition(data, mesh.weights, mesh.labels, mesh.residual, self.worker.identifiers)
            data.update()
            yield True
        rig = scene_io.our_armature([self._mesh(n) for n in names]) if answer.joints else None
        if rig is not None:  # a result live made itself has no armature: Synthesize makes it (never the artist's)
            root = np.array(self._context.scene.blendsynth.result.matrix_world)  # the joints are in the result's space
            scene_io.place_bones(self._context, rig, {b: root[:3, :3] @ p + root[:3, 3] for b, p in answer.joints.items()})
            yield True

    def _existing_result(self, context) -> list | None:
        """The result's mesh objects in the session's mesh order, when the result is in the scene
        and has one of the sculpt's topology for each of the session's meshes; else None."""
        s = context.scene.blendsynth
        names = [os.path.basename(p) for p in self.worker.mesh_paths]
        if s.result is None or not names or context.scene.objects.get(s.result.name) is None:
            return None  # (a result deleted from the scene, which the Result field still holds, is made again)
        mine = {scene_io.part_of(o): o for o in [s.result, *s.result.children_recursive] if o.type == "MESH"}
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
            label = f"{holder.name}_{name}" if holder is not None else f"{scene_io.stem(src.name)}_blendsynth"
            obj = bpy.data.objects.new(label, src.data.copy())
            obj.data.name = label
            obj[scene_io.PART_MARK] = name
            if obj.data.shape_keys:
                obj.shape_key_clear()
            context.scene.collection.objects.link(obj)
            obj.parent = holder
            made.append(obj)
        return made

    def close(self) -> None:
        self.worker.stop()  # its folder goes when its thread ends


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
    parts = [o for o in (bpy.data.objects.get(name) for name in live.sculpt_parts) if o is not None]
    objects = [sculpt, *sculpt.children_recursive, *parts]  # the meshes beside the sculpt the job reads too (Blender's import)
    ids = {o.original for o in objects} | {o.data.original for o in objects if o.data is not None}
    if any(u.id.original in ids and (u.is_updated_geometry or u.is_updated_transform) for u in depsgraph.updates):
        live.dirty = True


def _scene_of(key: int, live: Live) -> bpy.types.Scene | None:
    """The scene of ``live`` (by its pointer; by its name when an undo gave it another), or None."""
    scene = next((s for s in bpy.data.scenes if s.as_pointer() == key), None)
    return scene if scene is not None else bpy.data.scenes.get(live.scene_name)


def _step(key: int, live: Live, context: bpy.types.Context) -> bool:
    """One step of ``live`` (``Live.step``); a failure stops the scene's live mode and keeps its
    one line (a timer that raises is unregistered by Blender). False when it stopped."""
    try:
        live.step(context)
        return True
    except Exception as e:  # noqa: BLE001 - one line, in the panel and from wait()
        live.worker.error = live.worker.error or (str(e) if isinstance(e, BlendsynthError) else f"blendsynth live: {type(e).__name__}: {e}")
        _stop(key)
        return False


def _tick():
    """The timer: every scene's live steps in its own scene and view layer (the window shows one
    scene; ``bpy.context`` is that one's), with that scene's settings."""
    for key, live in list(_LIVE.items()):
        scene = _scene_of(key, live)
        if scene is None:
            live.worker.error = live.worker.error or f"live: the scene {live.scene_name!r} is gone; turn live on in a scene"
            _stop(key)
            continue
        if scene.as_pointer() != key:
            _LIVE[scene.as_pointer()] = _LIVE.pop(key)
            key = scene.as_pointer()
        live.scene_name = scene.name
        layer = scene.view_layers.get(live.view_layer) or scene.view_layers[0]
        with bpy.context.temp_override(scene=scene, view_layer=layer):
            _step(key, live, bpy.context)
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
    True when the result is then the exact answer for the sculpt, None when live was off; an
    InputError, live left on, when the result is in Edit Mode (the answer cannot go in yet)."""
    live = get(context.scene)
    if live is None:
        return None
    try:
        exact = live.flush(context)
    except BaseException:
        if live.held is None:  # the result in Edit Mode: live stays on, its answer waiting until the artist leaves it
            _stop(context.scene.as_pointer())
        raise
    _stop(context.scene.as_pointer())
    return exact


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
    ``timeout`` seconds pass (False): for Blender without an event loop. A change of the panel's
    options, library or sculpt is waited for too: it settles (``SETTLE_SECONDS``), the session
    restarts on it and its exact answer goes in. Raises the worker's error, one line, if it
    failed, and the line saying why when the answer cannot go in (the result in Edit Mode: live
    stays on, the answer waiting)."""
    context = context or bpy.context
    live = get(context.scene)
    if live is None:
        raise BlendsynthError("live is off: turn it on (bpy.ops.blendsynth.live(enable=True)) before waiting for it")
    live.dirty = True  # without an event loop no handler runs: look at the sculpt each time
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        if not _step(context.scene.as_pointer(), live, context) or live.worker.error:
            raise BlendsynthError(live.worker.error or "live stopped")
        if live.held is not None:
            raise BlendsynthError(live.held)
        done = live.applied and live.applied[-1][0] == live.worker.generation and live.applied[-1][1]
        if done and live.worker.idle() and live.current(context):
            return True
        time.sleep(0.005)
    return False
