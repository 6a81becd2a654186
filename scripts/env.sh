# Sourced by the other scripts: creates .venv on first use and (re)installs the
# project whenever pyproject.toml changed, so a fresh machine needs nothing else.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMP="$VENV/.blendsynth-installed"
# the extras wanted: scripts/test.sh adds blender (the bpy wheel, ~350 MB, for the extension's tests)
EXTRAS="${BLENDSYNTH_EXTRAS:-test,pyblish,batch}"
# the install builds the C kernels into the source folder (an editable install): their sources are in the
# stamp, so a changed kernel is rebuilt, never left stale beside code that calls what it lacks
KERNELS="$(cd "$ROOT" && { find src -name '*.c' -o -name '*.h' 2>/dev/null || true; } | LC_ALL=C sort | xargs -r cat | sha256sum | cut -d' ' -f1)"
SOURCES="$(sha256sum "$ROOT/pyproject.toml" | cut -d' ' -f1) $KERNELS"
# the stamp's first line is SOURCES, its second the extras installed (sorted): wanting a subset of them, in
# any order, installs nothing, so scripts/demo.sh after scripts/test.sh (or back) does not reinstall
extras_set() { tr ', ' '\n\n' | sed '/^$/d' | LC_ALL=C sort -u; }
HAVE_SOURCES="" HAVE_EXTRAS=""
if [ -f "$STAMP" ]; then
    HAVE_SOURCES="$(sed -n 1p "$STAMP")"
    HAVE_EXTRAS="$(sed -n 2p "$STAMP")"
fi
MISSING="$(comm -23 <(echo "$EXTRAS" | extras_set) <(echo "$HAVE_EXTRAS" | extras_set))"
INSTALL=0
if [ ! -x "$VENV/bin/python" ]; then
    # pip is silent for minutes: say why the terminal waits (stderr, so scripts' output stays clean)
    echo "blendsynth: setting up .venv (first run only, a few minutes) ..." >&2
    python3 -m venv "$VENV"
    INSTALL=1 HAVE_EXTRAS=""
elif [ "$HAVE_SOURCES" != "$SOURCES" ] || [ -n "$MISSING" ]; then
    echo "blendsynth: updating .venv (pyproject.toml, a C kernel or the extras changed, a few minutes) ..." >&2
    INSTALL=1
fi
if [ "$INSTALL" = 1 ]; then
    # the extras installed before stay installed (pip removes nothing): reinstalled with the wanted ones
    ALL="$(printf '%s,%s\n' "$EXTRAS" "$HAVE_EXTRAS" | extras_set | paste -sd, -)"
    LOG="$VENV/install.log"
    if ! { "$VENV/bin/python" -m pip install --upgrade pip \
           && "$VENV/bin/python" -m pip install -e "$ROOT[$ALL]"; } >"$LOG" 2>&1; then
        cat "$LOG" >&2
        echo "blendsynth: installing the project failed (log above, also in $LOG)" >&2
        exit 1
    fi
    printf '%s\n%s\n' "$SOURCES" "$ALL" > "$STAMP"
fi
export PATH="$VENV/bin:$PATH"
cd "$ROOT"
