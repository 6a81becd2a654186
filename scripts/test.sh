#!/usr/bin/env bash
# The test command of the README (and of .ci/run): set up, check the code's lint and format (ruff,
# configured in pyproject.toml), then run the suite twice: with the compiled kernels, then on the
# numpy path (BLENDSYNTH_KERNELS=0), as a machine without a C compiler runs it, so both paths stay
# tested end to end. Arguments go to pytest (e.g. `-m "not slow"`: the fast suite, under a minute).
source "$(dirname "$0")/env.sh"
ruff check .
ruff format --check .
python -m pytest "$@"
BLENDSYNTH_KERNELS=0 exec python -m pytest "$@"
