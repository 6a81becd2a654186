#!/usr/bin/env bash
# The test command of the README (and of .ci/run): set up, then run the suite twice: with the
# compiled kernels, then on the numpy path (BLENDSYNTH_KERNELS=0), as a machine without a C
# compiler runs it, so both paths stay tested end to end.
source "$(dirname "$0")/env.sh"
python -m pytest "$@"
BLENDSYNTH_KERNELS=0 exec python -m pytest "$@"
