# Sourced by the other scripts: creates .venv on first use and (re)installs the
# project whenever pyproject.toml changed, so a fresh machine needs nothing else.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMP="$VENV/.blendsynth-installed"
# the extras installed: scripts/test.sh adds blender (the bpy wheel, ~350 MB, for the extension's tests)
EXTRAS="${BLENDSYNTH_EXTRAS:-test,pyblish,batch}"
# the install builds the C kernels into the source folder (an editable install): their sources are in the
# stamp, so a changed kernel is rebuilt, never left stale beside code that calls what it lacks
KERNELS="$(cd "$ROOT" && { find src -name '*.c' -o -name '*.h' 2>/dev/null || true; } | LC_ALL=C sort | xargs -r cat | sha256sum | cut -d' ' -f1)"
WANT="$(sha256sum "$ROOT/pyproject.toml" | cut -d' ' -f1) $KERNELS $EXTRAS"
if [ ! -x "$VENV/bin/python" ]; then
    # pip is silent for minutes: say why the terminal waits (stderr, so scripts' output stays clean)
    echo "blendsynth: setting up .venv (first run only, a few minutes) ..." >&2
    python3 -m venv "$VENV"
elif [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$WANT" ]; then
    echo "blendsynth: updating .venv (pyproject.toml, a C kernel or the extras changed, a few minutes) ..." >&2
fi
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$WANT" ]; then
    LOG="$VENV/install.log"
    if ! { "$VENV/bin/python" -m pip install --upgrade pip \
           && "$VENV/bin/python" -m pip install -e "$ROOT[$EXTRAS]"; } >"$LOG" 2>&1; then
        cat "$LOG" >&2
        echo "blendsynth: installing the project failed (log above, also in $LOG)" >&2
        exit 1
    fi
    echo "$WANT" > "$STAMP"
fi
export PATH="$VENV/bin:$PATH"
cd "$ROOT"
