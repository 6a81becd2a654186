"""The ``blendsynth`` command line's parser: every subcommand, its arguments and their help.

``--help``, the README's summary and ``docs/cli.md`` (``python -m blendsynth.cli.reference``) are all
printed from this one parser; the option table's flags come from ``blendsynth.options`` through
``flags.add_option_flags``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from typing import NoReturn

from ..version import __version__
from .flags import add_flags, confinement, job_arguments, non_negative, ranged_int, stage_file

PROG = "blendsynth"


class Parser(argparse.ArgumentParser):
    """argparse's parser, with bad usage as blendsynth says it: exit 2, one line naming the (sub)command
    and where its help is; ``subcommands`` the parser of each subcommand (top level only)."""

    subcommands: Mapping[str, Parser] = {}

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message}\nsee `{self.prog} --help` for its usage\n")
        raise SystemExit(2)


Subcommands = argparse._SubParsersAction  # (what ``add_subparsers`` returns: argparse names no public type)


def build_parser() -> Parser:
    """The parser of the whole command line: a subcommand each, in the order ``--help`` lists them."""
    p = Parser(prog=PROG, description="Synthesize new blendshape characters from earlier ones (Ma & Lewis).")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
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
    p.subcommands = dict(sub.choices)  # unrecognized arguments are reported by the subcommand given them
    return p


def _subcommand(sub: Subcommands, name: str, about: str) -> Parser:
    """A subcommand whose one line (``blendsynth --help``'s list) also heads its own ``--help``."""
    return sub.add_parser(name, help=about, description=about)


def _synth_parser(sub: Subcommands) -> None:
    s = _subcommand(sub, "synth", "compose a sculpt from training characters and write the new character")
    job_arguments(
        s,
        target="the artist's rough neutral (file, optionally :/prim/path; default its defaultPrim)",
        output="the result stage (.usdc, or .usda for text); never an input",
    )
    s.add_argument(
        "--report",
        metavar="FILE.json",
        help="also write a machine-readable summary: inputs, parameters, per-step timings, BP energies, warnings, output",
    )
    add_flags(s, "strict", "max_memory")
    s.add_argument(
        "--overlay",
        type=stage_file,
        metavar="LAYER.usda",
        help="also write only the results as overs on the sculpt's meshes, a layer to sublayer over the sculpt's stage (the sculpt's file is never rewritten)",
    )
    s.add_argument(
        "--save-recipe",
        type=stage_file,
        metavar="RECIPE.usda",
        help="also write a recipe stage equivalent to this command line, for `blendsynth convert`",
    )
    s.add_argument("--bake", metavar="DIR", help="also bake UV-space maps of the result into DIR (see `blendsynth bake`)")
    s.add_argument(
        "--resolution",
        type=ranged_int(*RESOLUTION_RANGE),
        default=1024,
        metavar="R",
        help="with --bake: size of the maps in pixels (default 1024)",
    )
    s.add_argument("--preview", metavar="DIR", help="also write preview sheets of the result into DIR (see `blendsynth preview`)")
    add_flags(s, "plan", "plan_json", "quiet_verbose")


def _watch_parser(sub: Subcommands) -> None:
    w = _subcommand(sub, "watch", "synthesize, then re-synthesize each time the sculpt (or a layer it uses) is saved")
    job_arguments(
        w,
        target="the sculpt you are editing (file, optionally :/prim/path)",
        output="the result, replaced atomically after every save (a viewer reloading it never sees half a file)",
    )
    w.add_argument(
        "--overlay",
        type=stage_file,
        metavar="LAYER.usda",
        help="also rewrite the results as overs on the sculpt's meshes after every save",
    )
    w.add_argument(
        "--debounce",
        type=ranged_int(10, 60000),
        default=250,
        metavar="MS",
        help="wait until the sculpt's files have been quiet this long before re-solving (default 250 ms)",
    )
    add_flags(w, "quiet_verbose")


def _convert_parser(sub: Subcommands) -> None:
    c = _subcommand(sub, "convert", "synthesize every recipe (BlendsynthRecipeAPI prim) on a stage")
    c.add_argument("stage", metavar="RECIPE.usda", help="a stage with one or more recipes")
    c.add_argument(
        "--output", type=stage_file, metavar="NEW.usdc", help="the result, overriding blendsynth:recipe:output (one recipe only)"
    )
    c.add_argument("--overlay", type=stage_file, metavar="LAYER.usda", help="also write the results as overs (one recipe only)")
    confinement(c)
    add_flags(c, "time", "plan", "plan_json", "strict", "max_memory", "threads")
    c.add_argument("--report", metavar="FILE.json", help="write the reports of every recipe and the failures as JSON")
    c.add_argument("--bake", metavar="DIR", help="also bake UV-space maps of each result (a subfolder per recipe when there are several)")
    c.add_argument(
        "--preview", metavar="DIR", help="also write preview sheets of each result (a subfolder per recipe when there are several)"
    )
    add_flags(c, "quiet_verbose")


def _batch_parser(sub: Subcommands) -> None:
    bt = _subcommand(
        sub, "batch", "convert every recipe of one or more stages as tasks on Dask distributed (a local cluster or a farm's scheduler)"
    )
    bt.add_argument("stages", nargs="+", metavar="RECIPES.usda", help="stages with one or more recipes (as `convert` reads them)")
    where = bt.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=ranged_int(1, 1024),
        metavar="N",
        help="start a local cluster of N worker processes for the run (default: the machine's cores)",
    )
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="send the tasks to this running Dask scheduler (a farm's) instead")
    bt.add_argument(
        "--retries",
        type=ranged_int(0, 100),
        default=1,
        metavar="K",
        help="attempts after a failure before a recipe is reported failed (default 1)",
    )
    bt.add_argument("--report", metavar="R.json", help="write every recipe's output, time, worker and outcome as JSON")
    confinement(bt)
    add_flags(bt, "time", "plan", "plan_json", "strict", "quiet_verbose")


def _inspect_parser(sub: Subcommands) -> None:
    i = _subcommand(sub, "inspect", "print what blendsynth sees on a stage (characters, meshes, expressions, units, recipes, results)")
    i.add_argument("stage", metavar="STAGE.usd[:/Prim]", help="a training character, a sculpt, a recipe or a result")
    i.add_argument("--json", action="store_true", help="print JSON instead of text")
    i.add_argument("--check", action="store_true", help="also run the checks of `blendsynth validate` (exit 1 if any fails)")
    add_flags(i, "quiet_verbose")


def _bake_parser(sub: Subcommands) -> None:
    b = _subcommand(sub, "bake", "bake a result's weights, dominant character and residual into UV-space images")
    b.add_argument("stage", metavar="RESULT.usd", help="a stage written by blendsynth synth/convert")
    b.add_argument("--out", required=True, metavar="DIR", help="folder for <mesh>_maps.exr, <mesh>_dominant.png, <mesh>_residual.png")
    b.add_argument("--resolution", type=ranged_int(*RESOLUTION_RANGE), default=1024, metavar="R", help="map size in pixels (default 1024)")
    add_flags(b, "quiet_verbose")


def _preview_parser(sub: Subcommands) -> None:
    pr = _subcommand(sub, "preview", "render preview sheets: contact sheet, composition, expressions, residual")
    pr.add_argument(
        "stage", metavar="STAGE.usd", help="a result (its sculpt and training characters are found from its provenance) or a character"
    )
    pr.add_argument("--out", required=True, metavar="DIR", help="folder for the PNG sheets")
    pr.add_argument("--size", type=ranged_int(*PREVIEW_SIZE_RANGE), default=256, help="pixels per cell (default 256)")
    pr.add_argument(
        "--no-compare", action="store_true", help="do not show the nearest training character's expressions beside the result's"
    )
    add_flags(pr, "quiet_verbose")


def _validate_parser(sub: Subcommands) -> None:
    v = _subcommand(sub, "validate", "run UsdValidation and blendsynth's own checks; exit 1 if anything fails")
    v.add_argument("stage", metavar="STAGE.usd[:/Prim]", help="a training character, a sculpt, a recipe or a result")
    v.add_argument("--json", action="store_true", help="print the findings as JSON")
    v.add_argument("--strict", action="store_true", help="fail (exit 1) on warnings too, e.g. a preview written by watch")
    add_flags(v, "quiet_verbose")


def _diff_parser(sub: Subcommands) -> None:
    d = _subcommand(
        sub, "diff", "compare two results (or two characters on one topology): weights, neutral, every expression; exit 1 if they differ"
    )
    d.add_argument("a", metavar="A.usd[:/Prim]", help="the first character (a result, usually the earlier one)")
    d.add_argument("b", metavar="B.usd[:/Prim]", help="the second")
    d.add_argument(
        "--tolerance",
        type=non_negative,
        default=0.0,
        metavar="D",
        help="points and offsets closer than D (in A's units: B's points are converted into them) are the same (default 0: exactly)",
    )
    d.add_argument(
        "--weight-tolerance", type=non_negative, default=0.0, metavar="W", help="weights closer than W are the same (default 0: exactly)"
    )
    d.add_argument("--json", action="store_true", help="print the comparison as JSON")
    add_flags(d, "quiet_verbose")


def _plugin_path_parser(sub: Subcommands) -> None:
    pp = _subcommand(sub, "plugin-path", "print the folder of blendsynth's USD schema plugin, for a host's PXR_PLUGINPATH_NAME")
    add_flags(pp, "quiet_verbose")


def _blender_extension_parser(sub: Subcommands) -> None:
    be = _subcommand(
        sub, "blender-extension", "build the Blender 4.2+ extension zip (blendsynth and the wheels it needs) from this installation"
    )
    be.add_argument("--output", required=True, metavar="DIR", help="the folder the zip is written into (made if missing)")
    add_flags(be, "quiet_verbose")


#: Baked maps: below 8 pixels nothing is legible; above 16384 one float EXR is over 10 GB.
RESOLUTION_RANGE = (8, 16384)
#: Preview cells: below 32 pixels a face is a blot; above 4096 a 50-expression sheet is gigapixels.
PREVIEW_SIZE_RANGE = (32, 4096)
