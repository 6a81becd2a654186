"""Recipes as tasks on Dask distributed: ``blendsynth batch`` and ``submit`` for pipelines.

    from dask.distributed import Client
    from blendsynth.hosts import batch
    futures = batch.submit(client, ["crowd/recipes.usda"])        # one future per recipe prim
    for f in futures: f.result()                                 # a BatchRecord per recipe, or RecipeFailed

Every recipe prim of every stage given (as ``convert`` reads them) is one task.
Shared work is done once per worker: a training set that several recipes use
is read, converted, checked and its expressions memoized once per worker
process (``TrainingSet``), keyed by what composes it (the asset layers behind
the training prims with their modification times and sizes, and the text of
the recipe stage's own opinions on them), and reused by every later task on
that worker. The result of a task is the same as ``convert`` on that recipe
alone: the same code reads, composes, synthesizes and writes (atomically) it.

dask and distributed are the ``blendsynth[batch]`` extra (the README's set-up
installs it); they are imported only in this package, and only once a batch
runs, so the rest of the command line starts without them. ``records`` holds what a
batch reports, ``cluster`` where it runs (a local cluster, a farm's scheduler).
"""

from __future__ import annotations

import os
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, NoReturn

from ...errors import BlendsynthError
from ...outputs import NO_RECIPE_OUTPUT, Terminated, in_texture_folder_text, outputs_in_texture_folders, shared_texture_folder
from ...options import RunFlags
from .cluster import SCHEDULER_SCHEMES, WORKER_ENV, check_scheduler, connect, local_cluster
from .records import BatchRecord, BatchResult, RecipeFailed, WorkerStats, failure

__all__ = [
    "SCHEDULER_SCHEMES",
    "WORKER_ENV",
    "BatchRecord",
    "BatchResult",
    "Conversion",
    "RecipeFailed",
    "RecipeTask",
    "WorkerStats",
    "check_scheduler",
    "collect_tasks",
    "convert_one",
    "run_batch",
    "run_task",
    "submit",
]

if TYPE_CHECKING:  # (dask and distributed are the batch extra: imported where a batch runs)
    from distributed import Client, Future

    from ...job import JobReport
    from ...stage.load import TrainingSet

#: Training sets kept per worker process (least recently used dropped first):
#: a farm task list usually shares one or two training sets.
CACHE_SIZE = 2

_CACHE: OrderedDict[Hashable, TrainingSet] = OrderedDict()


@dataclass(frozen=True, kw_only=True)
class RecipeTask:
    """One recipe prim to convert."""

    stage_path: str  # absolute
    prim_path: str
    output: str  # absolute
    run: RunFlags = RunFlags()  # the frame read, strict (a task's threads are always 1)

    @property
    def where(self) -> str:
        return f"{self.stage_path}:{self.prim_path}"


def collect_tasks(
    stage_paths: Iterable[str],
    run: RunFlags = RunFlags(),
    output_root: str | None = None,
    allow_any_output: bool = False,
    refused: set[str] | None = None,
) -> tuple[list[RecipeTask], list[str]]:
    """Every recipe prim of the stages: (tasks, one-line failures of recipes that cannot even be scheduled).
    ``refused`` (if given) gets each refused recipe (``stage:/Prim``, or the stage where none could be read):
    one failure line may refuse several recipes."""
    refused = set() if refused is None else refused
    tasks, failures, inputs = _recipe_tasks(stage_paths, run, output_root, allow_any_output, refused)
    clashes, sharing, more = _shared_outputs(tasks)
    failures += more
    kept = []
    for t in tasks:  # no recipe may write what any recipe of the batch reads (its characters, sculpts, recipe stages)
        real = os.path.realpath(t.output)
        if real in clashes or id(t) in sharing:
            refused.add(t.where)
            continue
        if real in inputs:
            what = "a recipe stage" if real == os.path.realpath(inputs[real]) else f"a layer {inputs[real]} uses"
            failures.append(f"{t.where}: blendsynth:recipe:output {t.output} is an input of this batch ({what}); choose another output")
            refused.add(t.where)
            continue
        kept.append(t)
    return kept, failures


def _recipe_tasks(
    stage_paths: Iterable[str], run: RunFlags, output_root: str | None, allow_any_output: bool, refused: set[str]
) -> tuple[list[RecipeTask], list[str], dict[str, str]]:
    """(a task per recipe with an output it may write, the failures of the others, {real path of every
    layer any recipe stage uses: that stage})."""
    from ...stage.files import open_stage
    from ...stage.recipe import confined_output, find_recipes
    from ...stage.write import used_layer_paths

    tasks: list[RecipeTask] = []
    failures: list[str] = []
    inputs: dict[str, str] = {}
    for path in map(os.path.abspath, stage_paths):
        try:
            stage = open_stage(path)
        except BlendsynthError as e:
            failures.append(str(e))
            refused.add(path)
            continue
        for layer in sorted(used_layer_paths(stage) | {os.path.realpath(path)}):
            inputs.setdefault(layer, path)
        prims = find_recipes(stage)
        if not prims:
            failures.append(f"{path}: no prim has the BlendsynthRecipeAPI applied; nothing to convert")
            refused.add(path)
        for prim in prims:
            where = f"{path}:{prim.GetPath()}"
            try:
                out = confined_output(prim, where, output_root, allow_any_output)
                why = None if out else f"{where}: {NO_RECIPE_OUTPUT}"
            except BlendsynthError as e:
                out, why = None, str(e)
            if why or not out:
                failures.append(why or f"{where}: {NO_RECIPE_OUTPUT}")
                refused.add(where)
                continue
            tasks.append(RecipeTask(stage_path=path, prim_path=str(prim.GetPath()), output=os.path.abspath(out), run=run))
    return tasks, failures, inputs


def _shared_outputs(tasks: list[RecipeTask]) -> tuple[Mapping[str, list[RecipeTask]], set[int], list[str]]:
    """(the outputs several tasks write, the ids of the tasks refused for a textures folder, the failures):
    two recipes with one output, with one textures folder (out/A.usdc, out/A.usda), or one writing
    inside another's textures folder."""
    from ...stage.recipe import shared_outputs

    failures = []
    clashes = shared_outputs((t, t.output) for t in tasks)
    for real in sorted(clashes):
        group = clashes[real]
        failures.append(
            f"{group[0].output}: written by {len(group)} recipes ({', '.join(t.where for t in group)}); give each its own output"
        )
    folders = {
        real: group
        for real, group in shared_outputs(((t, t.output) for t in tasks), shared_texture_folder).items()
        if not all(os.path.realpath(t.output) in clashes for t in group)
    }
    for real in sorted(folders):
        group = folders[real]
        failures.append(
            f"{real}: the textures folder of {len(group)} recipes' outputs ({', '.join(f'{t.where} -> {t.output}' for t in group)}); "
            "give each output its own name (out/A.usdc and out/A.usda share out/A_textures)"
        )
    sharing = {id(t) for group in folders.values() for t in group}
    for t, out, owner, folder in outputs_in_texture_folders((t, t.output) for t in tasks):
        if id(t) not in sharing and os.path.realpath(t.output) not in clashes:
            failures.append(in_texture_folder_text(t.where, out, owner.where, folder))
            sharing.add(id(t))
    return clashes, sharing, failures


def _training_set(stage, recipe, target, chars, frame: float | None):
    """The worker's prepared training set for this recipe, and whether it was already there."""
    from ...stage.load import expression_memo_budget, prepare_training
    from ...stage.recipe import training_key

    key = training_key(stage, recipe, target, frame)
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit, True
    ts = prepare_training(
        chars, target, convert_units=recipe.job.convert_units, memo_budget=expression_memo_budget(_worker_memory_limit()) // CACHE_SIZE
    )
    _CACHE[key] = ts
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return ts, False


@dataclass(frozen=True)
class Conversion:
    """What ``convert_one`` did: the job's report, and whether this worker had the training set prepared."""

    report: JobReport
    cached_training: bool


def convert_one(task: RecipeTask) -> Conversion:
    """Convert one recipe in this process (a task body); raises BlendsynthError with one line."""
    from ...job import recipe_request, run_job
    from ...stage.load import attach_target
    from ...stage.files import crate_files_read_not_mapped, open_stage, quiet_native_stderr
    from ...stage.refs import time_code
    from ...stage.recipe import read_recipe, recipe_characters

    stage = open_stage(task.stage_path)
    if _CACHE:
        # layers stay open in this process while cached training sets hold their
        # stages: pick up files changed on disk since (a stat each when nothing did)
        with quiet_native_stderr(), crate_files_read_not_mapped():
            stage.Reload()
    prim = stage.GetPrimAtPath(task.prim_path)
    if not prim:
        raise BlendsynthError(f"{task.where}: no such prim (the stage changed since the batch was scheduled)")
    recipe = read_recipe(stage, prim, task.stage_path)
    tgt, chars = recipe_characters(stage, task.stage_path, recipe, time_code(task.run.time))
    ts, cached = _training_set(stage, recipe, tgt, chars, task.run.time)
    inputs = attach_target(ts, tgt, expressions=recipe.job.expressions)
    inputs.training_refs = [c.ref.text for c in chars]
    # Dask runs tasks side by side, one per worker thread: a task takes its one CPU
    req = recipe_request(recipe, inputs, task.output, replace(task.run, threads=1))
    return Conversion(report=run_job(inputs, req), cached_training=cached)


def run_task(task: RecipeTask) -> BatchRecord:
    """The Dask task: convert one recipe; RecipeFailed (its record, one line) when it cannot."""
    t = time.perf_counter()
    worker = _worker_address()
    try:
        done = convert_one(task)
    except BlendsynthError as e:
        text = str(e)
        reason = text if text.startswith(task.stage_path) else f"{task.where}: {text}"
        raise RecipeFailed(failure(reason, task.where, task.output, time.perf_counter() - t, worker)) from None
    except Exception as e:  # never a traceback in the batch's report
        reason = f"{task.where}: internal error: {type(e).__name__}: {e}"
        raise RecipeFailed(failure(reason, task.where, task.output, time.perf_counter() - t, worker)) from None
    report = done.report  # (the job's report, read as the job layer gives it)
    return BatchRecord(
        recipe=task.where,
        output=task.output,
        outcome="ok",
        seconds=time.perf_counter() - t,
        worker=worker,
        cached_training=done.cached_training,
        warnings=tuple(report.warnings),
        notes=tuple(report.notes),
    )


def _worker_memory_limit() -> float | None:
    """The Dask worker's memory limit (bytes), or None outside a worker or without a limit."""
    try:
        from distributed import get_worker

        limit = get_worker().memory_manager.memory_limit
    except (ImportError, ValueError, AttributeError):
        return None
    return float(limit) if limit else None


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "local"


def peak_memory_mb() -> float:
    """Peak resident memory of this process (MB): run on every worker for the report."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _fail(message: str) -> NoReturn:
    raise RecipeFailed(failure(message, message.split(": ", 1)[0], None, 0.0, "scheduler"))


def submit(
    client: Client,
    recipe_paths: Iterable[str],
    *,
    retries: int = 1,
    run: RunFlags = RunFlags(),
    output_root: str | None = None,
    allow_any_output: bool = False,
) -> list[Future]:
    """Schedule every recipe prim of the stages on ``client``; one future per recipe.

    Each future resolves to the recipe's ``BatchRecord`` or raises RecipeFailed
    (its record, with the one-line reason) after ``retries`` further attempts. A
    recipe that cannot even be scheduled (unreadable stage, no output, two
    recipes with one output) is a future that fails at once with its reason.
    """
    return _submit(client, recipe_paths, retries, run, output_root, allow_any_output)[0]


def _submit(
    client: Client, recipe_paths: Iterable[str], retries: int, run: RunFlags, output_root: str | None, allow_any_output: bool
) -> tuple[list[Future], dict[str, RecipeTask]]:
    """``submit``, and {future key: task} for the recipes scheduled."""
    import uuid

    tasks, failures = collect_tasks(recipe_paths, run, output_root, allow_any_output)
    futures: list[Future] = []
    by_key: dict[str, RecipeTask] = {}
    for t in tasks:
        key = f"blendsynth-{t.prim_path.strip('/')}-{uuid.uuid4().hex[:12]}"
        futures.append(client.submit(run_task, t, key=key, retries=retries, pure=False))
        by_key[key] = t
    futures += [client.submit(_fail, f, key=f"blendsynth-unscheduled-{uuid.uuid4().hex[:12]}", pure=False) for f in failures]
    return futures, by_key


def _failed_record(fut: Future, err: BaseException, by_key: Mapping[str, RecipeTask]) -> BatchRecord:
    if isinstance(err, RecipeFailed):
        return err.record
    task = by_key.get(str(fut.key))  # (our keys are strings)
    where = task.where if task else str(fut.key)
    reason = (
        f"{where}: the worker converting it died ({type(err).__name__}); nothing written for it "
        "(out of memory? check the worker's log, or rerun with fewer workers)"
    )
    return failure(reason, where, task.output if task else None, None, None)


def written_since(tasks: Iterable[RecipeTask], started_ns: int) -> list[str]:
    """The outputs of ``tasks`` written since ``started_ns`` (what an interrupted batch left, complete:
    every result is renamed into place whole)."""
    out = []
    for t in tasks:
        try:
            if os.stat(t.output).st_mtime_ns >= started_ns:
                out.append(t.output)
        except OSError:
            continue
    return sorted(out)


def run_batch(
    stage_paths: Iterable[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    retries: int = 1,
    run: RunFlags = RunFlags(),
    output_root: str | None = None,
    allow_any_output: bool = False,
    on_record: Callable[[BatchRecord, int, int], None] = lambda record, done, total: None,
    on_start: Callable[[str | None], None] = lambda dashboard: None,
    on_interrupted: Callable[[list[str]], None] = lambda written: None,
) -> BatchResult:
    """Run every recipe of the stages on a LocalCluster of ``workers`` processes, or on ``scheduler``.

    A recipe whose worker dies is a failed record like any other; the others go on. ``on_record(record,
    done, total)`` hears each as it finishes; on Ctrl-C or SIGTERM the rest are cancelled,
    ``on_interrupted`` hears the outputs written (each complete) and the interruption goes on up.
    """
    from ...extras import require_extra

    require_extra("batch", "blendsynth batch")
    if scheduler:
        scheduler = check_scheduler(scheduler)
    started_ns = time.time_ns()
    futures: list[Future] = []
    by_key: dict[str, RecipeTask] = {}
    cluster, dashboard = (None, None) if scheduler else local_cluster(workers or os.cpu_count() or 1)
    try:
        with connect(scheduler, cluster) as client:  # the default client: as_completed needs one
            on_start(dashboard)
            futures, by_key = _submit(client, stage_paths, retries, run, output_root, allow_any_output)
            records = _gather(futures, by_key, on_record)
            peaks = client.run(peak_memory_mb) if cluster is not None else {}
    except (KeyboardInterrupt, Terminated):  # stop the rest, then say which results are on disk
        for fut in futures:
            if not fut.done():
                fut.cancel()
        if cluster is not None:
            cluster.close()
            cluster = None
        on_interrupted(written_since(by_key.values(), started_ns))
        raise
    finally:
        if cluster is not None:
            cluster.close()
    return BatchResult(records, {k: WorkerStats(peak_rss_mb=v) for k, v in peaks.items()}, dashboard)


def _gather(
    futures: list[Future], by_key: Mapping[str, RecipeTask], on_record: Callable[[BatchRecord, int, int], None]
) -> list[BatchRecord]:
    """The records of ``futures`` as they finish, each told to ``on_record``."""
    from distributed import as_completed

    records = []
    for fut in as_completed(futures):
        try:
            rec = fut.result()
        except Exception as e:  # RecipeFailed, or the worker died (KilledWorker)
            rec = _failed_record(fut, e, by_key)
        records.append(rec)
        on_record(rec, len(records), len(futures))
    return records
