"""The ``blendsynth`` command line.

    blendsynth synth --target SCULPT.usd --training A.usd B.usd ... --output NEW.usdc [options]

Exit codes: 0 success, 1 failure (one line on stderr, nothing written),
2 bad usage. ``python -m blendsynth`` is the same program.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import time

from . import log
from .errors import BlendsynthError, UsageError
from .log import LOGGER
from .outputs import LAST_COMMITTED, SIGNALLED, Terminated, command_files, signals_as_exceptions
from .options import JobOptions, RunFlags, SynthOptions, check_value, shown_default, specs, whole_number
from .version import __version__

PROG = "blendsynth"


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # bad usage: exit 2, one line naming the (sub)command, and where the help is
        sys.stderr.write(f"{self.prog}: error: {message}\nsee `{self.prog} --help` for its usage\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="Synthesize new blendshape characters from earlier ones (Ma & Lewis).")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    p.subcommands = sub.choices  # {name: its parser}: unrecognized arguments are reported by it
    for add in (
        _synth_parser,
        _watch_parser,
        _convert_parser,
        _batch_parser,
        _inspect_parser,
        _bake_parser,
        _preview_parser,
        _validate_parser,
        _diff_parser,
        _plugin_path_parser,
        _blender_extension_parser,
    ):
        add(sub)
    return p


def _synth_parser(sub) -> None:
    s = sub.add_parser("synth", help="compose a sculpt from training characters and write the new character")
    _job_arguments(
        s,
        target="the artist's rough neutral (file, optionally :/prim/path; default its defaultPrim)",
        output="the result stage (.usdc, or .usda for text); never an input",
    )
    s.add_argument(
        "--report",
        metavar="FILE.json",
        help="also write a machine-readable summary: inputs, parameters, per-step timings, BP energies, warnings, output",
    )
    _flags(s, "strict", "max_memory")
    s.add_argument(
        "--overlay",
        type=_stage_file,
        metavar="LAYER.usda",
        help="also write only the results as overs on the sculpt's meshes, a layer to sublayer over the sculpt's stage (the sculpt's file is never rewritten)",
    )
    s.add_argument(
        "--save-recipe",
        type=_stage_file,
        metavar="RECIPE.usda",
        help="also write a recipe stage equivalent to this command line, for `blendsynth convert`",
    )
    s.add_argument("--bake", metavar="DIR", help="also bake UV-space maps of the result into DIR (see `blendsynth bake`)")
    s.add_argument(
        "--resolution",
        type=_ranged_int(*RESOLUTION_RANGE),
        default=1024,
        metavar="R",
        help="with --bake: size of the maps in pixels (default 1024)",
    )
    s.add_argument("--preview", metavar="DIR", help="also write preview sheets of the result into DIR (see `blendsynth preview`)")
    _flags(s, "plan", "plan_json", "quiet_verbose")


def _watch_parser(sub) -> None:
    w = sub.add_parser("watch", help="synthesize, then re-synthesize each time the sculpt (or a layer it uses) is saved")
    _job_arguments(
        w,
        target="the sculpt you are editing (file, optionally :/prim/path)",
        output="the result, replaced atomically after every save (a viewer reloading it never sees half a file)",
    )
    w.add_argument(
        "--overlay",
        type=_stage_file,
        metavar="LAYER.usda",
        help="also rewrite the results as overs on the sculpt's meshes after every save",
    )
    w.add_argument(
        "--debounce",
        type=_ranged_int(10, 60000),
        default=250,
        metavar="MS",
        help="wait until the sculpt's files have been quiet this long before re-solving (default 250 ms)",
    )
    _flags(w, "quiet_verbose")


def _convert_parser(sub) -> None:
    c = sub.add_parser("convert", help="synthesize every recipe (BlendsynthRecipeAPI prim) on a stage")
    c.add_argument("stage", metavar="RECIPE.usda", help="a stage with one or more recipes")
    c.add_argument(
        "--output", type=_stage_file, metavar="NEW.usdc", help="the result, overriding blendsynth:recipe:output (one recipe only)"
    )
    c.add_argument("--overlay", type=_stage_file, metavar="LAYER.usda", help="also write the results as overs (one recipe only)")
    _confinement(c)
    _flags(c, "time", "plan", "plan_json", "strict", "max_memory", "threads")
    c.add_argument("--report", metavar="FILE.json", help="write the reports of every recipe and the failures as JSON")
    c.add_argument("--bake", metavar="DIR", help="also bake UV-space maps of each result (a subfolder per recipe when there are several)")
    c.add_argument(
        "--preview", metavar="DIR", help="also write preview sheets of each result (a subfolder per recipe when there are several)"
    )
    _flags(c, "quiet_verbose")


def _batch_parser(sub) -> None:
    bt = sub.add_parser(
        "batch", help="convert every recipe of one or more stages as tasks on Dask distributed (a local cluster or a farm's scheduler)"
    )
    bt.add_argument("stages", nargs="+", metavar="RECIPES.usda", help="stages with one or more recipes (as `convert` reads them)")
    where = bt.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_ranged_int(1, 1024),
        metavar="N",
        help="start a local cluster of N worker processes for the run (default: the machine's cores)",
    )
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="send the tasks to this running Dask scheduler (a farm's) instead")
    bt.add_argument(
        "--retries",
        type=_ranged_int(0, 100),
        default=1,
        metavar="K",
        help="attempts after a failure before a recipe is reported failed (default 1)",
    )
    bt.add_argument("--report", metavar="R.json", help="write every recipe's output, time, worker and outcome as JSON")
    _confinement(bt)
    _flags(bt, "time", "plan", "plan_json", "strict", "quiet_verbose")


def _inspect_parser(sub) -> None:
    i = sub.add_parser("inspect", help="print what blendsynth sees on a stage (characters, meshes, expressions, units, recipes, results)")
    i.add_argument("stage", metavar="STAGE.usd[:/Prim]", help="a training character, a sculpt, a recipe or a result")
    i.add_argument("--json", action="store_true", help="print JSON instead of text")
    i.add_argument("--check", action="store_true", help="also run the checks of `blendsynth validate` (exit 1 if any fails)")
    _flags(i, "quiet_verbose")


def _bake_parser(sub) -> None:
    b = sub.add_parser("bake", help="bake a result's weights, dominant character and residual into UV-space images")
    b.add_argument("stage", metavar="RESULT.usd", help="a stage written by blendsynth synth/convert")
    b.add_argument("--out", required=True, metavar="DIR", help="folder for <mesh>_maps.exr, <mesh>_dominant.png, <mesh>_residual.png")
    b.add_argument("--resolution", type=_ranged_int(*RESOLUTION_RANGE), default=1024, metavar="R", help="map size in pixels (default 1024)")
    _flags(b, "quiet_verbose")


def _preview_parser(sub) -> None:
    pr = sub.add_parser("preview", help="render preview sheets: contact sheet, composition, expressions, residual")
    pr.add_argument(
        "stage", metavar="STAGE.usd", help="a result (its sculpt and training characters are found from its provenance) or a character"
    )
    pr.add_argument("--out", required=True, metavar="DIR", help="folder for the PNG sheets")
    pr.add_argument("--size", type=_ranged_int(*PREVIEW_SIZE_RANGE), default=256, help="pixels per cell (default 256)")
    pr.add_argument(
        "--no-compare", action="store_true", help="do not show the nearest training character's expressions beside the result's"
    )
    _flags(pr, "quiet_verbose")


def _validate_parser(sub) -> None:
    v = sub.add_parser("validate", help="run UsdValidation and blendsynth's own checks; exit 1 if anything fails")
    v.add_argument("stage", metavar="STAGE.usd[:/Prim]", help="a training character, a sculpt, a recipe or a result")
    v.add_argument("--json", action="store_true", help="print the findings as JSON")
    v.add_argument("--strict", action="store_true", help="fail (exit 1) on warnings too, e.g. a preview written by watch")
    _flags(v, "quiet_verbose")


def _diff_parser(sub) -> None:
    d = sub.add_parser(
        "diff", help="compare two results (or two characters on one topology): weights, neutral, every expression; exit 1 if they differ"
    )
    d.add_argument("a", metavar="A.usd[:/Prim]", help="the first character (a result, usually the earlier one)")
    d.add_argument("b", metavar="B.usd[:/Prim]", help="the second")
    d.add_argument(
        "--tolerance",
        type=_non_negative,
        default=0.0,
        metavar="D",
        help="points and offsets closer than D (in A's units: B's points are converted into them) are the same (default 0: exactly)",
    )
    d.add_argument(
        "--weight-tolerance", type=_non_negative, default=0.0, metavar="W", help="weights closer than W are the same (default 0: exactly)"
    )
    d.add_argument("--json", action="store_true", help="print the comparison as JSON")
    _flags(d, "quiet_verbose")


def _plugin_path_parser(sub) -> None:
    pp = sub.add_parser("plugin-path", help="print the folder of blendsynth's USD schema plugin, for a host's PXR_PLUGINPATH_NAME")
    _flags(pp, "quiet_verbose")


def _blender_extension_parser(sub) -> None:
    be = sub.add_parser(
        "blender-extension", help="build the Blender 4.2+ extension zip (blendsynth and the wheels it needs) from this installation"
    )
    be.add_argument("--output", required=True, metavar="DIR", help="the folder the zip is written into (made if missing)")
    _flags(be, "quiet_verbose")


#: Baked maps: below 8 pixels nothing is legible; above 16384 one float EXR is over 10 GB.
RESOLUTION_RANGE = (8, 16384)
#: Preview cells: below 32 pixels a face is a blot; above 4096 a 50-expression sheet is gigapixels.
PREVIEW_SIZE_RANGE = (32, 4096)


def _job_arguments(parser, *, target: str, output: str) -> None:
    """What synth and watch both take: the sculpt, the training characters, the result, the options."""
    parser.add_argument("--target", required=True, metavar="SCULPT.usd[:/Prim]", help=target)
    parser.add_argument(
        "--training",
        required=True,
        nargs="+",
        action="extend",  # --training A --training B: both
        metavar="CHAR.usd[:/Prim]",
        help="two or more training characters, same topology as the target (the flag may be repeated); NAME=CHAR.usd names one (default: its root prim, or its file's stem where root prims share a name)",
    )
    parser.add_argument("--output", required=True, type=_stage_file, metavar="NEW.usdc", help=output)
    parser.add_argument(
        "--name",
        type=_prim_name,
        help="root prim name of the result: letters, digits and _, not starting with a digit (default: the output file's name)",
    )
    add_option_flags(parser)
    _flags(parser, "time", "threads")


def _stage_file(text: str) -> str:
    """A stage blendsynth writes (argparse type): .usdc, .usda or .usd, known before any work."""
    from .outputs import not_a_stage_name

    if os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text!r} is a folder; name a file in it (NEW.usdc)")
    if not_a_stage_name(text):
        raise argparse.ArgumentTypeError(f"{text!r} must end in .usdc, .usda or .usd")
    return text


def _prim_name(text: str) -> str:
    """A USD prim name (argparse type): refused, not silently rewritten ('1 bad/name' became '__bad_name')."""
    import re

    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a prim name: use letters, digits and _, not starting with a digit")
    return text


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def _ranged_int(lo: int, hi: int):
    return _argparse_type(whole_number(lo, hi))


def _argparse_type(parse):
    """An argparse type from a parser of ``blendsynth.options`` (its ValueError is bad usage: exit 2)."""

    def convert(text: str):
        try:
            return parse(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    convert.__name__ = getattr(parse, "__name__", "value")
    return convert


def _checked(py_type, name, spec):
    """argparse type: parse, then the option's own check (a bad value is bad usage: exit 2)."""

    def convert(text: str):
        try:
            value = py_type(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a {'whole number' if py_type is int else 'number'}, got {text!r}") from None
        bad = check_value(name, spec, value)
        if bad:
            raise argparse.ArgumentTypeError(bad)
        return value

    convert.__name__ = py_type.__name__
    return convert


def add_option_flags(parser) -> None:
    """One flag per option of the table in ``blendsynth.options``."""
    for _, name, default, spec in specs():
        if not spec.flag:
            continue
        shown = shown_default(default, spec).strip("`")
        said = "(default" in spec.help  # the help says its default in its own words already
        kw = dict(dest=name, default=default, help=spec.help if said else f"{spec.help} (default {shown})")
        if isinstance(default, bool):
            kw["action"] = "store_true"
        elif spec.list_of:
            kw.update(nargs="+", metavar=spec.metavar)
        elif spec.choices:
            kw.update(choices=spec.choices, metavar=spec.metavar)
        else:
            kw.update(type=_checked(type(default), name, spec) if default is not None else str, metavar=spec.metavar)
        parser.add_argument(spec.flag, *spec.aliases, **kw)


def options_from_args(args) -> tuple[SynthOptions, JobOptions]:
    """The two option sets of a parsed ``synth`` command line."""
    return tuple(cls(**{name: getattr(args, name) for c, name, _, spec in specs(cls) if spec.flag}) for cls in (SynthOptions, JobOptions))


def _confinement(parser) -> None:
    g = parser.add_mutually_exclusive_group()
    g.add_argument(
        "--output-root",
        metavar="DIR",
        help="recipes may write only inside DIR (default: each inside the folder of the layer that authors its output)",
    )
    g.add_argument("--allow-any-output", action="store_true", help="let recipes write wherever their outputs point (trusted stages only)")


def _run_flag(default, spec) -> tuple[tuple[str, ...], dict]:
    """The argparse declaration of one ``RunFlags`` field."""
    if isinstance(default, bool):
        return (spec.flag,), dict(action="store_true", help=spec.help)
    return (spec.flag,), dict(type=_argparse_type(spec.parse), metavar=spec.metavar, help=spec.help.replace("%", "%%"))


#: The flags that mean the same wherever they appear, declared once: {name: (option strings, add_argument
#: keywords)}; each subcommand names the ones it takes (``_flags``). The job's own (--time, --strict,
#: --max-memory, --threads) come from ``RunFlags``, where the Python API gets them too.
JOB_FLAGS = {name: _run_flag(default, spec) for _, name, default, spec in specs(RunFlags)} | {
    "plan": (
        ("--plan",),
        dict(
            action="store_true",
            help=(
                "print the job as it would run and write nothing: characters and their files, expressions and inbetweens with "
                "who has them, the candidate sets, the outputs (checked), the memory estimate against what is allowed, a rough time"
            ),
        ),
    ),
    "plan_json": (("--json",), dict(action="store_true", help="with --plan: print the plan as JSON")),
    "log_file": (
        ("--log-file",),
        dict(
            metavar="PATH",
            help=(
                "also append every message, progress line and (on an internal error) traceback to PATH, with times and levels "
                "(a farm's log)"
            ),
        ),
    ),
}


def run_flags(args) -> RunFlags:
    """The ``RunFlags`` of a parsed command line (a flag the subcommand does not take keeps its default)."""
    return RunFlags(**{name: getattr(args, name) for _, name, _, _ in specs(RunFlags) if hasattr(args, name)})


_QUIET = ("--quiet", dict(action="store_true", help="print nothing but errors (nothing from USD, numpy or Dask either)"))
_VERBOSE = ("--verbose", dict(action="store_true", help="print every step and sub-step and, on an internal error, the traceback"))


def _flags(parser, *names: str) -> None:
    """Add the JOB_FLAGS ``names`` to a subcommand ("quiet_verbose": --quiet | --verbose, and --log-file)."""
    for name in names:
        if name == "quiet_verbose":
            g = parser.add_mutually_exclusive_group()
            for flag, kw in (_QUIET, _VERBOSE):
                g.add_argument(flag, **kw)
            name = "log_file"
        flags, kw = JOB_FLAGS[name]
        parser.add_argument(*flags, **kw)


def _training_problem(args) -> str | None:
    training = getattr(args, "training", None)
    if training is not None and len(training) < 2:
        return f"argument --training: needs at least 2 training characters, got {len(training)}"
    return None


def _json_problem(args) -> str | None:
    """synth, convert and batch print JSON only as a plan (their results are files; --report is the record)."""
    if hasattr(args, "plan") and getattr(args, "json", False) and not args.plan:
        return "argument --json: only with --plan (it prints the plan as JSON); for a record of the run, use --report FILE.json"
    return None


def _options_problem(args) -> str | None:
    """Options that do not go together (--lock without --lock-mask): bad usage, known before any work."""
    from .errors import InputError

    if not hasattr(args, "lock"):  # (the subcommands without the option flags)
        return None
    try:
        options_from_args(args)
    except InputError as e:
        return str(e)
    return None


#: --log-file is appended to: never a file blendsynth reads or writes as an asset.
_NOT_LOGS = (".usd", ".usda", ".usdc", ".usdz", ".json", ".png", ".exr", ".tif", ".tiff", ".jpg", ".jpeg")


#: The arguments a log file may not be: {argument: what its file is}.
_LOG_FILE_CLASHES = {
    "target": "an input (--target)",
    "training": "an input (--training)",
    "stage": "an input (the stage)",
    "stages": "an input (a recipe stage)",
    "a": "an input (A)",
    "b": "an input (B)",
    "output": "this command's output (--output)",
    "overlay": "this command's output (--overlay)",
    "report": "this command's output (--report)",
    "save_recipe": "this command's output (--save-recipe)",
}


def _same_file(path: str, file: str) -> str:
    """``path`` and how it is ``file``: "'x' is ", "'x' is a link to F, " or "'x' is the same file as F, "."""
    if os.path.abspath(path) == os.path.abspath(file):
        return f"{path!r} is "
    return f"{path!r} is {'a link to' if os.path.islink(path) else 'the same file as'} {file}, "


def _log_file_problem(args) -> str | None:
    """Why ``--log-file`` cannot be appended to (a stage, an image, a report, one of the job's files), or None."""
    path = getattr(args, "log_file", None)
    if not path:
        return None
    if os.path.splitext(path)[1].lower() in _NOT_LOGS:
        return f"argument --log-file: {path!r} looks like a stage, image or report, not a log; name a .log or .txt file"
    named = []  # (what it is, the file as given)
    for key, what in _LOG_FILE_CLASHES.items():
        value = getattr(args, key, None)
        for file in [value] if isinstance(value, str) else list(value or []) if key in ("training", "stages") else []:
            named.append((what, file.split("=", 1)[-1].split(":/", 1)[0]))
    from .outputs import same_file_in

    real = os.path.realpath(path)
    files = [file for _, file in named]
    for what, file in named:
        if file and same_file_in(file, {real}):  # (a hard link too: the log is appended to in place)
            return f"argument --log-file: {_same_file(path, file)}{what}; name another"
    if os.path.isdir(path):
        return f"argument --log-file: {path!r} is a folder; name a file in it"
    return _log_file_read(path, real, files, args)


def _log_file_read(path: str, real: str, stages: list[str], args) -> str | None:
    """Why ``--log-file`` cannot be appended to because the command reads it: a layer of one of its
    stages or a file they name (a texture, a mask), or one of its image arguments; followed
    through links. (Every job's own plan checks again: ``outputs.command_files``.)"""
    from .outputs import same_file_in

    for key in ("region_mask", "lock", "lock_mask"):
        value = getattr(args, key, None)
        if value and same_file_in(value, {real}):
            return f"argument --log-file: {_same_file(path, value)}an input (--{key.replace('_', '-')}); name another"
    if not os.path.exists(real):
        return None  # a new file: nothing reads it
    from .stage.write import stage_files

    for stage in stages:
        used = stage_files(stage) if stage and os.path.isfile(stage) else {}
        same = same_file_in(real, used)
        if same is not None:
            return f"argument --log-file: {path!r} is {same} ({used[same]}), which the stage {stage} reads; name another"
    return None


def _cmd_synth(args) -> int:
    from .job.pipeline import SynthRequest, synth_stages

    options, job = options_from_args(args)
    req = SynthRequest(
        target=args.target,
        training=args.training,
        output=args.output,
        options=options,
        job=job,
        run=run_flags(args),
        name=args.name,
        overlay=args.overlay,
        save_recipe=args.save_recipe,
        bake=args.bake,
        bake_resolution=args.resolution,
        preview=args.preview,
        report=args.report,
    )
    if args.plan:
        from .job.pipeline import format_plan, plan_stages

        plan = plan_stages(req)
        sys.stdout.write(json.dumps(plan, indent=2) + "\n" if args.json else format_plan(plan) + "  nothing written (--plan)\n")
        for r in plan["refusals"]:  # what the run would refuse with, as its error (exit 1, as the run would)
            LOGGER.error(r)
        return 1 if plan["refusals"] else 0
    report = synth_stages(req, args.progress)  # writes --report with the rest, all or nothing
    args.progress.end_line()
    s = report["solver"]
    LOGGER.info(
        f"wrote {args.output}: {len(report['characters'])} characters, {report['points']} points, "
        f"{report['written']['blend_shapes']} blend shapes ({report['written']['inbetweens']} inbetweens); "
        f"BP {s['bp_iterations']} iteration{'s' * (s['bp_iterations'] != 1)} ({s['bp_stop_reason']}); {report['timings']['total']:.2f} s"
    )
    return 0


def _cmd_watch(args) -> int:
    from .hosts.watch import watch_and_resolve

    options, job = options_from_args(args)

    def say(line: str) -> None:
        if line.startswith("error: "):
            LOGGER.error(line.removeprefix("error: "))
        elif line.startswith("warning: "):
            LOGGER.warning(line.removeprefix("warning: "))
        elif line.startswith("internal error: "):
            LOGGER.error(line.removeprefix("internal error: "), extra={"label": "internal error"})
        else:
            LOGGER.info(line, extra={"label": ""})

    LOGGER.addFilter(_once := log.OnlyOnce())  # the same note or warning after every save: said the first time
    try:
        return watch_and_resolve(
            args.target,
            args.training,
            args.output,
            options,
            job,
            run_flags(args),
            say=say,
            name=args.name,
            overlay=args.overlay,
            debounce_ms=args.debounce,
        )
    finally:
        LOGGER.removeFilter(_once)


def _cmd_convert(args) -> int:
    from .job.pipeline import convert_recipes, format_plan, time_text

    result = convert_recipes(
        args.stage,
        output=args.output,
        overlay=args.overlay,
        run=run_flags(args),
        bake=args.bake,
        preview=args.preview,
        report=args.report,
        output_root=args.output_root,
        allow_any_output=args.allow_any_output,
        progress=args.progress,
        plan=args.plan,
    )
    args.progress.end_line()
    if args.plan:  # each recipe's plan; the recipes that would fail, as errors (exit 1, as the run would)
        if args.json:
            sys.stdout.write(json.dumps({"recipes": result.reports, "failures": result.failures}, indent=2) + "\n")
        else:
            total = sum(p["time_estimate"] for p in result.reports)
            sys.stdout.write(
                "".join(format_plan(p) for p in result.reports)
                + f"convert: {len(result.reports)} recipe(s), {len(result.failures)} refused; about {time_text(total)} in all (rough); "
                "nothing written (--plan)\n"
            )
        for f in result.failures:
            LOGGER.error(f)
        return 1 if result.failures else 0
    for rep in result.reports:
        LOGGER.info(f"{rep['target']}: wrote {rep['output']}")
    for f in result.failures:
        LOGGER.error(f)
    return 1 if result.failures else 0


def _cmd_batch(args) -> int:
    from .hosts.batch import collect_tasks, run_batch

    if args.plan:
        from .job.pipeline import format_batch_plan, plan_batch

        plan = plan_batch(args.stages, run_flags(args), args.output_root, args.allow_any_output, workers=args.workers)
        sys.stdout.write(json.dumps(plan, indent=2) + "\n" if args.json else format_batch_plan(plan))
        for f in plan["failures"]:
            LOGGER.error(f)
        return 1 if plan["failures"] else 0
    report_out = None
    if args.report:  # checked before any task runs: never a file a recipe stage uses, nor an output or inside its textures
        from .job.pipeline import command_report

        outputs = [t.output for t in collect_tasks(args.stages, allow_any_output=True)[0]]
        report_out = command_report(args.report, args.stages, outputs)

    clock = {}

    def started(dashboard):
        clock["start"] = time.perf_counter()
        if dashboard:
            LOGGER.info(f"dashboard: {dashboard}")

    def finished(rec, done, total):
        level, line = batch_record_line(rec, done, total, time.perf_counter() - clock.get("start", time.perf_counter()))
        LOGGER.log(level, line)

    try:
        result = run_batch(
            args.stages,
            workers=args.workers,
            scheduler=args.scheduler,
            retries=args.retries,
            run=run_flags(args),
            output_root=args.output_root,
            allow_any_output=args.allow_any_output,
            on_record=finished,
            on_start=started,
        )
    except (KeyboardInterrupt, Terminated) as e:  # the results already written are complete: say which
        name = "SIGTERM" if isinstance(e, Terminated) else "SIGINT"
        written = getattr(e, "written", [])  # what is on disk, counted by run_batch once the workers stopped
        if written:
            LOGGER.error(
                f"interrupted ({name}) after writing {len(written)} recipe result(s), each complete "
                f"({', '.join(written)}); the others were not written",
                extra={"label": ""},
            )
        else:
            LOGGER.error(f"interrupted ({name}); no recipe result written, previous outputs kept", extra={"label": ""})
        return 128 + (signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT)
    if report_out is not None:
        from .job.pipeline import write_json

        with report_out:
            write_json(
                report_out.temp_for(args.report), {"recipes": result.records, "workers": result.workers, "dashboard": result.dashboard}
            )
            report_out.commit()
    ok = len(result.records) - len(result.failed)
    LOGGER.info(f"{ok} of {len(result.records)} recipes converted" + (f", {len(result.failed)} failed" if result.failed else ""))
    return 1 if result.failed else 0


def batch_record_line(rec: dict, done: int, total: int, elapsed: float) -> tuple[int, str]:
    """(logging level, line) for a batch record: what it wrote or why it failed, and the time the
    batch has left (the recipes so far at their mean pace) once it has run a while."""
    left = f"; {log.eta_text(elapsed / done * (total - done))}" if done < total and elapsed >= log.ETA_AFTER_SECONDS else ""
    if rec["outcome"] == "ok":
        cached = ", training set reused" if rec.get("cached_training") else ""
        return (
            logging.INFO,
            f"[{done}/{total}] {rec['recipe']}: wrote {rec['output']} ({rec['seconds']:.1f} s on {rec['worker']}{cached}){left}",
        )
    return logging.ERROR, f"[{done}/{total}] {rec['reason']}{left}"


def _cmd_inspect(args) -> int:
    from .stage.inspect import format_text, inspect_stage
    from .stage.validate import format_findings

    info = inspect_stage(args.stage, check=args.check)
    findings = info.findings
    text = format_text(info) + (format_findings(args.stage, findings) if findings is not None else "")
    sys.stdout.write(json.dumps(info.to_json(), indent=2) + "\n" if args.json else text)
    return 1 if findings and any(f.is_error for f in findings) else 0


def _cmd_validate(args) -> int:
    from .stage.validate import format_findings, validate_stage

    findings = validate_stage(args.stage)
    sys.stdout.write(json.dumps([f.to_json() for f in findings], indent=2) + "\n" if args.json else format_findings(args.stage, findings))
    return 1 if any(f.is_error or args.strict for f in findings) else 0


def _into_folder(folder: str, source: str, make, names) -> list[str]:
    """Run ``make(staging_folder)`` and move what it wrote into ``folder``, all or nothing; ``names``
    the files it will write, refused before any work where one would overwrite a file it reads."""
    from .outputs import OutputSet
    from .stage.pictures import pictures_read_files

    with OutputSet(protected=pictures_read_files(source)) as out:
        out.add_folder(folder, "--out")
        out.expect_files(folder, names, "--out")
        made = make(out.staging_for(folder))
        out.commit()
    return [os.path.join(folder, os.path.basename(f)) for f in made]


def _cmd_bake(args) -> int:
    from .outputs import bake_files
    from .stage.pictures import ResultView, bake_stage

    names = bake_files([ms.rel_path for ms, *_ in ResultView(args.stage).meshes])
    for f in _into_folder(args.out, args.stage, lambda staging: bake_stage(args.stage, staging, args.resolution), names):
        LOGGER.info(f"wrote {f}")
    return 0


def _cmd_preview(args) -> int:
    from .stage.pictures import preview_stage

    notes: list[str] = []

    def render(staging):
        made, more = preview_stage(args.stage, staging, args.size, compare=not args.no_compare)
        notes.extend(more)
        return made

    from .outputs import PREVIEW_FILES

    files = _into_folder(args.out, args.stage, render, PREVIEW_FILES)
    for n in notes:
        LOGGER.info(f"note: {n}")
    for f in files:
        LOGGER.info(f"wrote {f}")
    return 0


def _cmd_diff(args) -> int:
    from .stage.diff import diff_stages, format_diff

    d = diff_stages(args.a, args.b, args.tolerance, args.weight_tolerance)
    sys.stdout.write(json.dumps(d.to_json(), indent=2) + "\n" if args.json else format_diff(d))
    return 1 if d.differ else 0


def _cmd_plugin_path(args) -> int:
    from .stage.schema import schema_dir

    sys.stdout.write(schema_dir() + "\n")
    return 0


def _cmd_blender_extension(args) -> int:
    from .hosts.blender.extension import build_extension

    path = build_extension(args.output)
    LOGGER.info(f"wrote {path}: in Blender 4.2+, Edit > Preferences > Get Extensions > Install from Disk")
    return 0


COMMANDS = {
    "blender-extension": _cmd_blender_extension,
    "diff": _cmd_diff,
    "plugin-path": _cmd_plugin_path,
    "batch": _cmd_batch,
    "synth": _cmd_synth,
    "watch": _cmd_watch,
    "bake": _cmd_bake,
    "preview": _cmd_preview,
    "convert": _cmd_convert,
    "inspect": _cmd_inspect,
    "validate": _cmd_validate,
}


def readme_tables() -> str:
    """The README's command-line tables: every subcommand's arguments, from the parser that
    ``--help`` prints (the option table's flags are the table of ``options.readme_table``)."""
    parser = build_parser()
    options = {name for _, name, _, spec in specs() if spec.flag}
    flags = ", ".join(f"`{spec.flag}`" for _, _, _, spec in specs() if spec.flag)  # every one, in the option table's order
    about = {a.dest: a.help for a in parser._subparsers._group_actions[0]._choices_actions}
    out = []
    for name, sub in parser.subcommands.items():
        rows, with_options = [], False
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            if action.dest in options:
                with_options = True
                continue
            rows.append(f"| {_argument_cell(action)} | {(action.help or '').replace('%%', '%')} |")
        if with_options:
            rows.append(f"| the options above | {flags}, as in the option table |")
        out.append(f"`{PROG} {name}`: {about[name]}\n\n| argument | meaning |\n| --- | --- |\n" + "\n".join(rows) + "\n")
    return "\n".join(out)


def _argument_cell(action) -> str:
    if not action.option_strings:  # a positional
        return f"`{action.metavar}{' ...' if action.nargs == '+' else ''}`"
    takes = action.nargs != 0
    metavar = action.metavar or action.dest.upper()
    flags = [f"`{f}{f' {metavar}' if takes else ''}{' ...' if action.nargs == '+' else ''}`" for f in action.option_strings]
    return ", ".join(flags) + (" (required)" if action.required else "")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # named by the subcommand they were given to, not the top-level usage
        parser.subcommands[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    bad = _log_file_problem(args) or _training_problem(args) or _json_problem(args) or _options_problem(args)
    if bad:
        parser.subcommands[args.command].error(bad)
    verbose = getattr(args, "verbose", False)
    log_file = None
    if getattr(args, "log_file", None):
        try:
            log_file = log.open_log_file(args.log_file)
        except OSError as e:
            sys.stderr.write(f"{PROG}: error: --log-file {args.log_file}: cannot append to it ({e.strerror}); name a writable file\n")
            return 1
    try:
        with log.command_line(quiet=getattr(args, "quiet", False), verbose=verbose, log_file=log_file) as line:
            args.progress = line
            return _run(args, verbose)
    except UsageError as e:  # bad usage known once a stage was opened: as argparse's (exit 2), on the real stderr
        parser.subcommands[args.command].error(str(e))


def _run(args, verbose: bool) -> int:
    """The subcommand, its failures as one line each (through the ``blendsynth`` logger)."""
    try:
        with signals_as_exceptions(), command_files({getattr(args, "log_file", None): "--log-file"}):
            return COMMANDS[args.command](args)
    except UsageError as e:
        LOGGER.debug(f"bad usage: {e}")  # (--log-file); main reports it once the terminal is the real one again
        raise
    except BlendsynthError as e:
        LOGGER.error(str(e))
        return 1
    except (KeyboardInterrupt, Terminated) as e:
        return _interrupted(signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT)
    except MemoryError:  # the estimate admitted it, the machine did not have it (other processes, a lower ulimit)
        LOGGER.error(
            "out of memory: this machine (or its limits) could not give the job what it needed; "
            "close other work, use fewer characters, points or expressions, or pass a lower --max-memory to be "
            "told before the work starts"
        )
        return 1
    except Exception as e:  # never a bare traceback for a user
        if SIGNALLED:  # SIGTERM landed inside a USD call and came back out as another error: interrupted
            LOGGER.debug(f"after {signal.Signals(SIGNALLED[-1]).name}", exc_info=True)
            return _interrupted(SIGNALLED[-1])
        LOGGER.debug("internal error", exc_info=True)  # the traceback: in --log-file always, on the terminal with --verbose
        LOGGER.error(f"{type(e).__name__}: {e} (rerun with --verbose for details; please report it)", extra={"label": "internal error"})
        return 1


def _interrupted(signum: int) -> int:
    """One line saying what an interrupted job left (OutputSet kept it all or nothing); 128 + the signal."""
    # LAST_COMMITTED: it came while the last files were being renamed into place
    LOGGER.error(log.interrupted_text(signal.Signals(signum).name, len(LAST_COMMITTED)), extra={"label": ""})
    return 128 + signum


def run() -> None:
    """The command, exit code and all (``blendsynth.__main__.run``, the console script's entry point,
    which also covers the imports of this module)."""
    from .__main__ import run

    run()
