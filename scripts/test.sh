#!/usr/bin/env bash
# The test command of the README (and of .ci/run): set up, then run the suite.
source "$(dirname "$0")/env.sh"
exec python -m pytest "$@"
