"""No machine timings in the code's comments and docstrings (decision 018).

A comment saying "3x faster" or "0.2 s" was true on one machine on one day and goes stale
silently. The reason a constant or a code path is what it is stays in words; the measured figures
live in decision 018's dated tables (and docs/benchmarks.md), where they can be re-measured.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "blendsynth"

#: A figure with a unit of time ("0.2 s", "36 -> 25 ms", "2.35-2.57 s", "3 min") or a speed-up
#: ("3x faster", "1.3-1.9x slower"). Not a power or an exponent's tail (``k^2 s``, ``5e-8 s``).
TIMING = re.compile(
    r"(?<![\w.^-])\d+(?:\.\d+)?(?:\s*(?:-|to|->)\s*\d+(?:\.\d+)?)?\s*"
    r"(?:(?:ms|s|sec|secs|seconds?|min|mins|minutes?|h|hours?|us|µs|ns|microseconds?|milliseconds?)\b(?![-'])"
    r"|x\s+(?:faster|slower|quicker|the\s+speed))",
    re.IGNORECASE,
)

#: Figures that are not measurements, each a fragment of the comment or docstring line that
#: carries it (fragments, not file names: the modules move) and why it may stay.
ALLOWED = {
    "'12 s', '3.5 min', '1.2 h'": "examples of how the plan's duration formatter writes a time",
    "'about 40 s left', 'about 3 min left'": "examples of how the progress line writes the time left",
}


def comments_and_docstrings(source: str) -> list[tuple[int, str]]:
    """(line, text) of every comment and every module, class and function docstring line."""
    found = [(tok.start[0], tok.string) for tok in tokenize.generate_tokens(io.StringIO(source).readline) if tok.type == tokenize.COMMENT]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = node.body[0] if node.body else None
            if isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant) and isinstance(doc.value.value, str):
                found += [(doc.lineno + i, line) for i, line in enumerate(doc.value.value.splitlines())]
    return sorted(found)


def c_comments(source: str) -> list[tuple[int, str]]:
    """(line, text) of every line of a C file's comments."""
    found = []
    for match in re.finditer(r"/\*.*?\*/|//[^\n]*", source, re.DOTALL):
        first = source.count("\n", 0, match.start()) + 1
        found += [(first + i, line) for i, line in enumerate(match.group(0).splitlines())]
    return found


def timings(text: str) -> list[str]:
    """The timing figures in one line of comment, unless the line is an allowed use."""
    if any(fragment in text for fragment in ALLOWED):
        return []
    return [match.group(0) for match in TIMING.finditer(text)]


def timings_in(path: Path, name: str) -> list[str]:
    """'name:line: figure: the line' for every timing in a source file's comments and docstrings."""
    source = path.read_text(encoding="utf-8")
    if not TIMING.search(source):
        return []  # most files: no figure anywhere, so none to look for among the comments (tokenizing is slow)
    lines = comments_and_docstrings(source) if path.suffix == ".py" else c_comments(source)
    return [f"{name}:{line}: {figure!r}: {text.strip()}" for line, text in lines for figure in timings(text)]


def test_no_comment_or_docstring_in_src_carries_a_machine_timing():
    files = sorted(p for p in SRC.rglob("*") if p.suffix in {".py", ".c", ".h"})
    assert len(files) > 50
    found = [hit for path in files for hit in timings_in(path, str(path.relative_to(SRC)))]
    assert found == [], "move the figure to decision 018 (dated) and say why in words:\n" + "\n".join(found)


def test_every_allowed_use_is_still_in_the_code():
    sources = [p.read_text(encoding="utf-8") for p in SRC.rglob("*.py")]
    texts = [text for source in sources if any(f in source for f in ALLOWED) for _, text in comments_and_docstrings(source)]
    assert [fragment for fragment in ALLOWED if not any(fragment in text for text in texts)] == []


def test_figures_with_units_of_time_and_speed_ups_are_found():
    assert timings("# a multiply was 2x faster than a masked assignment") == ["2x faster"]
    assert timings("one shape 36 -> 25 ms, reading 0.46-0.50 s, 3 min, 1.3-1.9x slower, 0.1 us") == [
        "36 -> 25 ms",
        "0.46-0.50 s",
        "3 min",
        "1.3-1.9x slower",
        "0.1 us",
    ]


def test_maths_sizes_and_units_without_a_figure_are_not_timings():
    assert timings("-Lap u + k^2 u = -div e + k^2 s: screened Poisson") == []
    assert timings("#: together 5e-8 s per texel, the model's constant") == []
    assert timings("#: how often the timer looks for changes (s); 2 shapes; 270 MB; 10x tighter") == []


def test_a_c_comment_with_a_timing_is_found(tmp_path):
    kernel = tmp_path / "k.c"
    kernel.write_text("int f(void) { return 0; } /* the gathers,\n   3x faster */\n// 2 ms a call\n", encoding="utf-8")
    assert timings_in(kernel, "k.c") == ["k.c:2: '3x faster': 3x faster */", "k.c:3: '2 ms': // 2 ms a call"]
