"""Recipes as tasks on Dask distributed: ``blendsynth batch`` and ``submit`` for pipelines.

    from dask.distributed import Client
    from blendsynth.hosts import batch
    futures = batch.submit(client, ["crowd/recipes.usda"])        # one future per recipe prim
    for f in futures: f.result()                                 # a dict per recipe, or RecipeFailed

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
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from ..errors import BlendsynthError, UsageError
from ..outputs import NO_RECIPE_OUTPUT, Terminated, in_texture_folder_text, outputs_in_texture_folders, shared_texture_folder
from ..options import RunFlags
from ..job import JobReport, PlanSummary, format_plan, plan_inputs, recipe_failure, recipe_job, time_text

#: Training sets kept per worker process (least recently used dropped first):
#: a farm task list usually shares one or two training sets.
CACHE_SIZE = 2

_CACHE: OrderedDict = OrderedDict()


class RecipeFailed(Exception):
    """A recipe that could not be converted: args = (one-line reason, worker address, seconds, recipe, output)."""

    @property
    def reason(self) -> str:
        return self.args[0]

    def __str__(self) -> str:
        return self.reason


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
    stage_paths,
    run: RunFlags = RunFlags(),
    output_root: str | None = None,
    allow_any_output: bool = False,
    refused: set[str] | None = None,
) -> tuple[list[RecipeTask], list[str]]:
    """Every recipe prim of the stages: (tasks, one-line failures of recipes that cannot even be scheduled).
    ``refused`` (if given) gets each refused recipe (``stage:/Prim``, or the stage where none could be read):
    one failure line may refuse several recipes."""
    refused = set() if refused is None else refused
    from ..stage.read import open_stage
    from ..stage.recipe import confined_output, find_recipes, shared_outputs

    from ..stage.write import used_layer_paths

    tasks, failures = [], []
    inputs: dict[str, str] = {}  # real path of every layer any recipe stage of the batch uses -> that stage
    for path in stage_paths:
        path = os.path.abspath(path)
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
            try:
                out = confined_output(prim, f"{path}:{prim.GetPath()}", output_root, allow_any_output)
            except BlendsynthError as e:
                failures.append(str(e))
                refused.add(f"{path}:{prim.GetPath()}")
                continue
            if not out:
                failures.append(f"{path}:{prim.GetPath()}: {NO_RECIPE_OUTPUT}")
                refused.add(f"{path}:{prim.GetPath()}")
                continue
            tasks.append(RecipeTask(path, str(prim.GetPath()), os.path.abspath(out), run))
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


def convert_one(task: RecipeTask) -> JobReport:
    """Convert one recipe in this process (a task body); raises BlendsynthError with one line."""
    from ..job import recipe_request, run_job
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
    report = run_job(inputs, req)
    report.cached_training = cached
    return report


def run_task(task: RecipeTask) -> dict:
    """The Dask task: convert one recipe; RecipeFailed (one line) when it cannot."""
    t = time.perf_counter()
    worker = _worker_address()
    try:
        report = convert_one(task)
    except BlendsynthError as e:
        text = str(e)
        raise RecipeFailed(
            text if text.startswith(task.stage_path) else f"{task.where}: {text}", worker, time.perf_counter() - t, task.where, task.output
        ) from None
    except Exception as e:  # never a traceback in the batch's report
        raise RecipeFailed(
            f"{task.where}: internal error: {type(e).__name__}: {e}", worker, time.perf_counter() - t, task.where, task.output
        ) from None
    return {
        "recipe": task.where,
        "output": task.output,
        "outcome": "ok",
        "seconds": time.perf_counter() - t,
        "worker": worker,
        "cached_training": report.cached_training,
        "warnings": report.warnings,
        "notes": report.notes,
    }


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


def _fail(message: str):
    raise RecipeFailed(message, "scheduler", 0.0, message.split(": ", 1)[0])


def submit(
    client, recipe_paths, *, retries: int = 1, run: RunFlags = RunFlags(), output_root: str | None = None, allow_any_output: bool = False
) -> list:
    """Schedule every recipe prim of the stages on ``client``; one future per recipe.

    Each future resolves to the recipe's record (a dict: recipe, output,
    outcome, seconds, worker, cached_training, warnings) or raises
    RecipeFailed (its one-line reason) after ``retries`` further attempts. A
    recipe that cannot even be scheduled (unreadable stage, no output, two
    recipes with one output) is a future that fails at once with its reason.
    """
    return _submit(client, recipe_paths, retries, run, output_root, allow_any_output)[0]


def _submit(client, recipe_paths, retries, run, output_root, allow_any_output):
    """``submit``, and {future key: task} for the recipes scheduled."""
    import uuid

    tasks, failures = collect_tasks(recipe_paths, run, output_root, allow_any_output)
    futures, by_key = [], {}
    for t in tasks:
        key = f"blendsynth-{t.prim_path.strip('/')}-{uuid.uuid4().hex[:12]}"
        futures.append(client.submit(run_task, t, key=key, retries=retries, pure=False))
        by_key[key] = t
    futures += [client.submit(_fail, f, key=f"blendsynth-unscheduled-{uuid.uuid4().hex[:12]}", pure=False) for f in failures]
    return futures, by_key


@dataclass
class BatchResult:
    records: list[dict]
    workers: dict
    dashboard: str | None

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.records if r["outcome"] != "ok"]


#: Environment of the local cluster's worker processes. Dask's default also sets
#: MALLOC_TRIM_THRESHOLD_=65536, which fixes glibc's mmap threshold so every large
#: numpy temporary is mmapped and unmapped again, which doubles a recipe's time
#: (decision 018). One BLAS thread per worker: the workers are the parallelism.
WORKER_ENV = {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1}


def _local_cluster(workers: int):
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


def _failed_record(fut, err: BaseException, by_key: dict) -> dict:
    if isinstance(err, RecipeFailed):
        reason, worker, seconds, where, output = (list(err.args) + [None] * 5)[:5]
        return {"recipe": where, "output": output, "outcome": "failed", "reason": reason, "seconds": seconds, "worker": worker}
    task = by_key.get(fut.key)
    where = task.where if task else str(fut.key)
    return {
        "recipe": where,
        "output": task.output if task else None,
        "outcome": "failed",
        "reason": f"{where}: the worker converting it died ({type(err).__name__}); nothing written for it "
        "(out of memory? check the worker's log, or rerun with fewer workers)",
        "seconds": None,
        "worker": None,
    }


def written_since(tasks, started_ns: int) -> list[str]:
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
    stage_paths,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    retries: int = 1,
    run: RunFlags = RunFlags(),
    output_root: str | None = None,
    allow_any_output: bool = False,
    on_record=lambda record, done, total: None,
    on_start=lambda dashboard: None,
) -> BatchResult:
    """Run every recipe of the stages on a LocalCluster of ``workers`` processes, or on ``scheduler``.

    A recipe whose worker dies is a failed record like any other; the others go on.
    """
    from ..extras import require_extra

    require_extra("batch", "blendsynth batch")
    from distributed import Client, as_completed

    if scheduler:
        scheduler = check_scheduler(scheduler)
    started_ns = time.time_ns()
    futures, by_key = [], {}
    cluster, dashboard = (None, None) if scheduler else _local_cluster(workers or os.cpu_count() or 1)
    try:
        try:
            client = Client(scheduler or cluster, timeout=f"{SCHEDULER_CONNECT_SECONDS:g}s")
        except Exception as e:  # OSError, TimeoutError, or what another scheme's comm raises (an SSL handshake refused)
            if not scheduler:
                raise  # our own local cluster: not an address to check
            why = " ".join(str(e).split()) or type(e).__name__
            raise BlendsynthError(
                f"--scheduler {scheduler}: the Dask client could not connect ({why}); is the scheduler running?"
            ) from None
        with client:  # the default client: as_completed needs one
            on_start(dashboard)
            futures, by_key = _submit(client, stage_paths, retries, run, output_root, allow_any_output)
            records = []
            for fut in as_completed(futures):
                try:
                    rec = fut.result()
                except Exception as e:  # RecipeFailed, or the worker died (KilledWorker)
                    rec = _failed_record(fut, e, by_key)
                records.append(rec)
                on_record(rec, len(records), len(futures))
            workers_info = client.run(peak_memory_mb) if cluster is not None else {}
    except (KeyboardInterrupt, Terminated) as e:  # stop the rest, then say which results are on disk
        for fut in futures:
            if not fut.done():
                fut.cancel()
        if cluster is not None:
            cluster.close()
            cluster = None
        e.written = written_since(by_key.values(), started_ns)
        raise
    finally:
        if cluster is not None:
            cluster.close()
    return BatchResult(records, {k: {"peak_rss_mb": v} for k, v in workers_info.items()}, dashboard)


@dataclass
class BatchPlan:
    """What ``batch --plan`` prints (``format_batch_plan``) or writes as JSON (``to_json``)."""

    recipes: list[PlanSummary]  # each recipe's plan (its ``recipe`` says which)
    failures: list[str]
    refused: int  # recipes (or unreadable stages), not failure lines: one line may refuse two recipes
    workers: int
    time_estimate: float  # seconds for the whole batch on ``workers`` of this machine's kind

    def to_json(self) -> dict[str, Any]:
        return {
            "recipes": [p.to_json() for p in self.recipes],
            "failures": self.failures,
            "refused": self.refused,
            "workers": self.workers,
            "time_estimate": self.time_estimate,
        }


def plan_batch(
    stage_paths: Sequence[str],
    run: RunFlags = RunFlags(),
    output_root: str | None = None,
    allow_any_output: bool = False,
    workers: int | None = None,
) -> BatchPlan:
    """What ``batch`` would run, checked as it would be: every recipe's plan (``plan_inputs``), the recipes it
    would refuse, and the time the whole batch would take on ``workers`` of this machine's kind."""
    from ..stage.read import open_stage

    refused: set[str] = set()
    tasks, failures = collect_tasks(stage_paths, run, output_root=output_root, allow_any_output=allow_any_output, refused=refused)
    plans: list[PlanSummary] = []
    stages = {}
    for t in tasks:
        try:
            if t.stage_path not in stages:
                stages[t.stage_path] = open_stage(t.stage_path)
            stage = stages[t.stage_path]
            req, inputs = recipe_job(stage, stage.GetPrimAtPath(t.prim_path), t.stage_path, t.output, t.run)
            plans.append(replace(plan_inputs(inputs, req), recipe=t.where))
            failures += [recipe_failure(t.stage_path, t.where, r) for r in plans[-1].refusals]
            if plans[-1].refusals:
                refused.add(t.where)
        except BlendsynthError as e:
            failures.append(recipe_failure(t.stage_path, t.where, e))
            refused.add(t.where)
    workers = workers or os.cpu_count() or 1
    total = sum(p.time_estimate for p in plans)
    return BatchPlan(plans, failures, len(refused), workers, total / max(1, min(workers, len(plans) or 1)))


def format_batch_plan(plan: BatchPlan) -> str:
    """The words of ``plan_batch``."""
    text = "".join(format_plan(p) for p in plan.recipes)
    text += "".join(f"  refused: {f}\n" for f in plan.failures)
    n = len([p for p in plan.recipes if not p.refusals])
    return text + (
        f"batch: {n} recipe(s) to convert, {plan.refused} refused; about {time_text(plan.time_estimate)} "
        f"on {plan.workers} worker(s) of this machine's kind (rough); nothing written (--plan)\n"
    )
