#!/usr/bin/env bash
# The test command of the README (and of .ci/run): set up, check the code's lint and format (ruff,
# configured in pyproject.toml) and its types (mypy, likewise), run the suite with the compiled kernels, then run the tests marked
# `kernels` (those whose code goes through a compiled kernel, and the end-to-end comparisons of
# whole jobs) again on the numpy path (BLENDSYNTH_KERNELS=0), as a machine without a C compiler
# runs them, so both paths stay tested end to end. The rest of the suite does not depend on which
# path computes the numbers: running it twice would only double the wait.
# Arguments go to both pytest runs (e.g. `-m "not slow"`: the fast tier; a file; `-x`); a `-m`
# expression is combined with `kernels` for the second run, and a selection with no kernel tests
# in it skips that run (pytest's exit 5) instead of failing; with no arguments (CI) it fails.
# The test extras include blender (bpy, Blender 4.2 as a module, for the extension's tests; they
# skip, saying why, on a Python bpy is not built for).
given=$#
BLENDSYNTH_EXTRAS="${BLENDSYNTH_EXTRAS:-test,pyblish,batch,blender}" source "$(dirname "$0")/env.sh"
ruff check .
ruff format --check .
# the type checker ([tool.mypy] in pyproject.toml: src/blendsynth, every function's body; docs/development.md)
mypy
# On every core (pytest-xdist; at most 8 workers, each holds USD and numpy), a file to a worker
# (--dist loadfile): a module's fixtures (the built wheel, a solved library) are made once. On the
# 2-core machine two workers take about half the wall of one when it is quiet (the times:
# docs/benchmarks.md#the-test-suite). `-n 0` among the arguments runs it in one process (for --pdb, -s).
parallel=(-n auto --maxprocesses 8 --dist loadfile)
python -m pytest "${parallel[@]}" "$@"

# The second run: the same arguments, its `-m EXPR` turned into `-m "kernels and (EXPR)"`.
marker="kernels"
args=()
while [ $# -gt 0 ]; do
    case "$1" in
        -m) marker="kernels and ($2)"; shift 2 ;;
        -m*) marker="kernels and (${1#-m})"; shift ;;
        *) args+=("$1"); shift ;;
    esac
done
rc=0
BLENDSYNTH_KERNELS=0 python -m pytest "${parallel[@]}" -m "$marker" ${args[@]+"${args[@]}"} || rc=$?
if [ "$rc" -eq 5 ] && [ "$given" -gt 0 ]; then
    echo "scripts/test.sh: no test marked kernels in this selection: nothing to re-run on the numpy path"
    exit 0
elif [ "$rc" -eq 5 ]; then
    echo "scripts/test.sh: no test is marked kernels: the numpy path went untested (docs/development.md)" >&2
fi
exit "$rc"
