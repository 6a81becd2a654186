"""The README is a user's guide: at most 500 lines, both commands with how long each takes, the
figures linked from docs/benchmarks.md rather than copied."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: The issue's bound: what does not fit goes to docs/reference.md or docs/cli.md.
MAX_LINES = 500


def anchors(markdown: str) -> set[str]:
    """GitHub's anchors of a Markdown file's headings (lower case, punctuation dropped, spaces to -)."""
    found = set()
    for line in markdown.splitlines():
        match = re.match(r"^#{1,6}\s+(.*?)\s*$", line)
        if match:
            text = re.sub(r"[^\w\- ]", "", match.group(1).lower())
            found.add(text.replace(" ", "-"))
    return found


def test_the_readme_is_at_most_500_lines():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_LINES, f"README.md has {len(lines)} lines, at most {MAX_LINES}: move reference material to docs/"


def test_the_quick_start_gives_both_commands_the_fast_tier_and_links_their_times():
    text = README.read_text(encoding="utf-8")
    quick_start = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    for command in ("bash scripts/demo.sh", "bash scripts/test.sh", 'pytest -m "not slow"'):
        assert command in quick_start, f"the quick start should say `{command}`"
    assert "docs/benchmarks.md#the-quick-start" in quick_start
    assert "docs/benchmarks.md#the-test-suite" in quick_start


def test_every_link_into_docs_benchmarks_names_a_heading_there():
    text = README.read_text(encoding="utf-8")
    headings = anchors((ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8"))
    linked = set(re.findall(r"docs/benchmarks\.md#([\w-]+)", text))
    assert linked, "the README should link its figures in docs/benchmarks.md"
    assert sorted(linked - headings) == []


def test_the_readme_quotes_no_speed_up_it_could_link_instead():
    text = README.read_text(encoding="utf-8")
    assert re.findall(r"\d+(?:\.\d+)?(?:-\d+(?:\.\d+)?)?x (?:faster|slower)|\d ?ms\)? ?->|-> ?\d+(?:\.\d+)? ?(?:ms|s)\b", text) == []


def test_anchors_are_made_as_github_makes_them():
    assert anchors("# The test suite\n## Studio libraries and watch (2026-12-22)\n") == {
        "the-test-suite",
        "studio-libraries-and-watch-2026-12-22",
    }


def python_api_example(markdown: str) -> str:
    """The first ```python block under the README's "## Python API" heading."""
    section = markdown.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    match = re.search(r"^```python\n(.*?)^```$", section, re.MULTILINE | re.DOTALL)
    assert match, "the README's Python API section should hold a ```python example"
    return match.group(1)


def test_the_readmes_python_api_example_runs_as_written():
    code = python_api_example(README.read_text(encoding="utf-8"))
    namespace: dict[str, object] = {}
    exec(compile(code, "README.md (Python API)", "exec"), namespace)
    # the example's own asserts check the one-call result; the streamed steps must agree with it
    result, neutral, shape = namespace["result"], namespace["neutral"], namespace["shape"]
    assert abs(result.neutral - neutral).max() < 1e-9, "synthesize() and the steps with the same options should agree"
    assert abs(result.expressions[0].offsets - shape.offsets).max() < 1e-9, "both should transfer the expression alike"


def test_the_python_api_example_is_found_under_its_heading():
    markdown = "# x\n## Python API\n\ntext\n\n```python\nx = 1\n```\n\n## Hosts\n\n```python\ny = 2\n```\n"
    assert python_api_example(markdown) == "x = 1\n"
