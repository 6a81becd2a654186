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
installs it); they are imported only here, so the rest of the command line
starts without them.
"""

from __future__ import annotations

import os
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Literal, NoReturn

from ..errors import BlendsynthError, UsageError
from ..outputs import NO_RECIPE_OUTPUT, Terminated, in_texture_folder_text, outputs_in_texture_folders, shared_texture_folder
from ..options import RunFlags

if TYPE_CHECKING:  # (dask and distributed are the batch extra: imported where a batch runs)
    from distributed import Client, Future, LocalCluster

    from ..job.pipeline import JobReport
    from ..stage.load import TrainingSet

#: Training sets kept per worker process (least recently used dropped first):
#: a farm task list usually shares one or two training sets.
CACHE_SIZE = 2

_CACHE: OrderedDict[tuple, TrainingSet] = OrderedDict()


@dataclass(frozen=True)
class BatchRecord:
    """What became of one recipe of a batch: written (``outcome`` "ok") or failed, with its one-line ``reason``.

    ``to_json()`` is the recipe's entry in ``batch --report`` (a failed one has a reason and no
    warnings; a written one the reverse). ``seconds`` and ``worker`` are None for a recipe whose
    worker died (nothing measured them).
    """

    recipe: str  # stage:/Prim (or the stage, for one that could not be read)
    output: str | None
    outcome: Literal["ok", "failed"]
    seconds: float | None
    worker: str | None  # the Dask worker's address, "local" outside one, "scheduler" for a recipe never scheduled
    reason: str | None = None  # failed: the one line saying why
    cached_training: bool = False  # ok: the worker had this training set prepared already
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.outcome == "ok"

    def to_json(self) -> dict[str, Any]:
        head: dict[str, Any] = {"recipe": self.recipe, "output": self.output, "outcome": self.outcome}
        if not self.ok:
            return head | {"reason": self.reason, "seconds": self.seconds, "worker": self.worker}
        return head | {
            "seconds": self.seconds,
            "worker": self.worker,
            "cached_training": self.cached_training,
            "warnings": list(self.warnings),
            "notes": list(self.notes),
        }


class RecipeFailed(Exception):
    """A recipe that could not be converted; ``record`` says which, where and why (args = (record,), so it
    pickles across Dask as it is)."""

    def __init__(self, record: BatchRecord):
        super().__init__(record)

    @property
    def record(self) -> BatchRecord:
        return self.args[0]

    @property
    def reason(self) -> str:
        return self.record.reason or ""

    def __str__(self) -> str:
        return self.reason


def _failure(reason: str, recipe: str, output: str | None, seconds: float | None, worker: str | None) -> BatchRecord:
    return BatchRecord(recipe=recipe, output=output, outcome="failed", reason=reason, seconds=seconds, worker=worker)


@dataclass(frozen=True)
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
    from ..stage.read import open_stage
    from ..stage.recipe import confined_output, find_recipes
    from ..stage.write import used_layer_paths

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
            tasks.append(RecipeTask(path, str(prim.GetPath()), os.path.abspath(out), run))
    return tasks, failures, inputs


def _shared_outputs(tasks: list[RecipeTask]) -> tuple[dict[str, list[RecipeTask]], set[int], list[str]]:
    """(the outputs several tasks write, the ids of the tasks refused for a textures folder, the failures):
    two recipes with one output, with one textures folder (out/A.usdc, out/A.usda), or one writing
    inside another's textures folder."""
    from ..stage.recipe import shared_outputs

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
    from ..stage.load import expression_memo_budget, prepare_training
    from ..stage.recipe import training_key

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
    from ..job.pipeline import recipe_request, run_job
    from ..stage.load import attach_target
    from ..stage.read import crate_files_read_not_mapped, open_stage, quiet_native_stderr, time_code
    from ..stage.recipe import read_recipe, recipe_characters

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
        raise RecipeFailed(_failure(reason, task.where, task.output, time.perf_counter() - t, worker)) from None
    except Exception as e:  # never a traceback in the batch's report
        reason = f"{task.where}: internal error: {type(e).__name__}: {e}"
        raise RecipeFailed(_failure(reason, task.where, task.output, time.perf_counter() - t, worker)) from None
    report = done.report  # (the job's report, read as the job layer gives it)
    return BatchRecord(
        recipe=task.where,
        output=task.output,
        outcome="ok",
        seconds=time.perf_counter() - t,
        worker=worker,
        cached_training=done.cached_training,
        warnings=tuple(report["warnings"]),
        notes=tuple(report.get("notes", [])),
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
    raise RecipeFailed(_failure(message, message.split(": ", 1)[0], None, 0.0, "scheduler"))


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


@dataclass(frozen=True)
class WorkerStats:
    """What one worker process of the local cluster used."""

    peak_rss_mb: float  # its peak resident memory

    def to_json(self) -> dict[str, Any]:
        return {"peak_rss_mb": self.peak_rss_mb}


@dataclass
class BatchResult:
    """What ``run_batch`` did: a record per recipe, in the order they finished; ``to_json()`` is
    ``batch --report``."""

    records: list[BatchRecord]
    workers: Mapping[str, WorkerStats]  # {worker address: its stats}; empty on a farm's scheduler
    dashboard: str | None

    @property
    def failed(self) -> list[BatchRecord]:
        return [r for r in self.records if not r.ok]

    def to_json(self) -> dict[str, Any]:
        return {
            "recipes": [r.to_json() for r in self.records],
            "workers": {k: w.to_json() for k, w in self.workers.items()},
            "dashboard": self.dashboard,
        }


#: Environment of the local cluster's worker processes. Dask's default also sets
#: MALLOC_TRIM_THRESHOLD_=65536, which fixes glibc's mmap threshold so every large
#: numpy temporary is mmapped and unmapped again, which doubles a recipe's time
#: (decision 018). One BLAS thread per worker: the workers are the parallelism.
WORKER_ENV = {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1}


def _local_cluster(workers: int) -> tuple[LocalCluster, str | None]:
    import logging

    import dask
    from distributed import LocalCluster

    import importlib.util

    dashboard = "127.0.0.1:0" if importlib.util.find_spec("bokeh") else None  # the dashboard needs bokeh
    with dask.config.set({"distributed.nanny.pre-spawn-environ": dict(WORKER_ENV)}):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=dashboard,
            silence_logs=logging.CRITICAL,
        )  # failures are reported by us, in one line
    return cluster, (cluster.dashboard_link if dashboard else None)


#: A scheduler that does not take a TCP connection within this many seconds is not there.
SCHEDULER_CONNECT_SECONDS = 5.0
#: A Dask scheduler speaks first: its handshake frame arrives as soon as a connection
#: opens (measured: 8 bytes of length, 58, then the frame). A server silent this long
#: (an HTTP server waits for a request) is not a Dask scheduler.
SCHEDULER_GREETING_SECONDS = 3.0
#: The handshake frame is tens of bytes; a first "length" above this is another protocol
#: (an HTTP reply read as a length is exabytes: the allocation that used to fail).
GREETING_MAX_BYTES = 1 << 20
#: Schemes distributed speaks; only tcp:// is probed (tls:// waits for our hello); ucx:// and tls:// need
#: more than distributed itself (``_check_scheme_support``).
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


def check_scheduler(address: str) -> str:
    """The scheduler address, refused in one line unless a Dask scheduler answers there (a malformed
    address is bad usage, ``UsageError``; a well-formed one where none answers, ``BlendsynthError``).

    ``tcp://HOST:PORT`` (or ``HOST:PORT``): connect, then read the scheduler's
    greeting and check it is Dask's protocol, before any Dask client code
    touches the socket (which would hang, or allocate what a foreign reply says).
    """
    import socket
    import struct

    text = address.strip()
    scheme, _, rest = text.rpartition("://")
    scheme = scheme or "tcp"
    host, _, port = rest.rpartition(":")
    if scheme not in SCHEDULER_SCHEMES or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UsageError(f"--scheduler {address}: not a scheduler address; give tcp://HOST:PORT (what `dask scheduler` prints)")
    _check_scheme_support(address, scheme)
    host = host.strip("[]")
    try:
        sock = socket.create_connection((host, int(port)), timeout=SCHEDULER_CONNECT_SECONDS)
    except socket.gaierror:
        raise BlendsynthError(f"--scheduler {address}: no such host {host!r}; check the address") from None
    except OSError as e:
        why = "does not answer" if isinstance(e, TimeoutError) else (e.strerror or str(e)).lower()
        raise BlendsynthError(f"--scheduler {address}: {why}; is the Dask scheduler running there?") from None
    try:
        if scheme == "tcp":
            sock.settimeout(SCHEDULER_GREETING_SECONDS)
            head = b""
            try:
                while len(head) < 8:
                    chunk = sock.recv(8 - len(head))
                    if not chunk:
                        break
                    head += chunk
            except OSError:
                pass
            if len(head) < 8 or not 0 < struct.unpack("<Q", head)[0] <= GREETING_MAX_BYTES:
                raise BlendsynthError(
                    f"--scheduler {address}: something answers there, but not a Dask scheduler; "
                    "check the port (`dask scheduler` prints its tcp:// address)"
                )
    finally:
        sock.close()
    return text if "://" in text else f"tcp://{text}"


def _check_scheme_support(address: str, scheme: str) -> None:
    """Refuse in one line a scheme this installation cannot speak (before any connection):
    ucx:// without distributed-ucxx (distributed's own UCX was removed), tls:// without the
    client's certificates in the Dask configuration (distributed would fail on a None context)."""
    import importlib.util

    if scheme == "ucx" and importlib.util.find_spec("distributed_ucxx") is None:
        raise BlendsynthError(
            f"--scheduler {address}: ucx:// needs the distributed-ucxx package, which is not installed "
            "(pip install distributed-ucxx-cu12, or -cu13 for CUDA 13); or give the scheduler's tcp:// address"
        )
    if scheme == "tls":
        import ssl

        from distributed.security import Security

        try:
            context = Security().get_connection_args("client")["ssl_context"]
        except (OSError, ssl.SSLError, ValueError) as e:
            raise BlendsynthError(
                f"--scheduler {address}: the Dask TLS configuration (distributed.comm.tls) cannot be loaded: {e}; check its files"
            ) from None
        if context is None:
            raise BlendsynthError(
                f"--scheduler {address}: tls:// needs the client's certificates in the Dask configuration "
                "(distributed.comm.tls.ca-file, .client.cert and .client.key, or DASK_DISTRIBUTED__COMM__TLS__CA_FILE ...); "
                "set them, or give the scheduler's tcp:// address"
            )


def _failed_record(fut: Future, err: BaseException, by_key: Mapping[str, RecipeTask]) -> BatchRecord:
    if isinstance(err, RecipeFailed):
        return err.record
    task = by_key.get(str(fut.key))  # (our keys are strings)
    where = task.where if task else str(fut.key)
    reason = (
        f"{where}: the worker converting it died ({type(err).__name__}); nothing written for it "
        "(out of memory? check the worker's log, or rerun with fewer workers)"
    )
    return _failure(reason, where, task.output if task else None, None, None)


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
    from ..extras import require_extra

    require_extra("batch", "blendsynth batch")
    if scheduler:
        scheduler = check_scheduler(scheduler)
    started_ns = time.time_ns()
    futures: list[Future] = []
    by_key: dict[str, RecipeTask] = {}
    cluster, dashboard = (None, None) if scheduler else _local_cluster(workers or os.cpu_count() or 1)
    try:
        with _connect(scheduler, cluster) as client:  # the default client: as_completed needs one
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


def _connect(scheduler: str | None, cluster: LocalCluster | None) -> Client:
    """A client of the farm's scheduler (one line when it cannot connect) or of our own cluster."""
    from distributed import Client

    try:
        return Client(scheduler or cluster, timeout=f"{SCHEDULER_CONNECT_SECONDS:g}s")
    except Exception as e:  # OSError, TimeoutError, or what another scheme's comm raises (an SSL handshake refused)
        if not scheduler:
            raise  # our own local cluster: not an address to check
        why = " ".join(str(e).split()) or type(e).__name__
        raise BlendsynthError(f"--scheduler {scheduler}: the Dask client could not connect ({why}); is the scheduler running?") from None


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
