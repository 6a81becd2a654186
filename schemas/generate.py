"""Regenerate generatedSchema.usda and plugInfo.json from schema.usda.

    python schemas/generate.py            # rewrite the committed files
    python schemas/generate.py --check    # exit 1 if they are stale (what the tests do)

Runs OpenUSD's usdGenSchema (needs jinja2, a test dependency) into a
temporary folder, then makes its plugInfo.json loadable without a compiled
library: the CMake placeholders become "." and LibraryPath goes (a codeless
schema has no library).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
FILES = ("generatedSchema.usda", "plugInfo.json")


def generate(out_dir: str) -> None:
    """Write the two plugin files for schema.usda into out_dir."""
    res = subprocess.run(
        [sys.executable, "-m", "pxr.Usd.usdGenSchema", os.path.join(HERE, "schema.usda"), out_dir],
        capture_output=True, text=True,
    )
    if res.returncode:
        raise RuntimeError(f"usdGenSchema failed:\n{res.stdout}\n{res.stderr}")
    path = os.path.join(out_dir, "plugInfo.json")
    text = open(path).read()
    header, body = text[: text.index("{")], text[text.index("{"):]
    info = json.loads(body)
    for plugin in info["Plugins"]:
        plugin.pop("LibraryPath", None)
        plugin["ResourcePath"] = "."
        plugin["Root"] = "."
    with open(path, "w") as f:
        f.write(header + json.dumps(info, indent=4, sort_keys=True) + "\n")


def stale_files() -> list[str]:
    """The committed files that differ from a fresh generation."""
    with tempfile.TemporaryDirectory() as tmp:
        generate(tmp)
        return [f for f in FILES if open(os.path.join(tmp, f)).read() != open(os.path.join(HERE, f)).read()]


def main(argv: list[str]) -> int:
    if argv == ["--check"]:
        stale = stale_files()
        if stale:
            print(f"stale: {', '.join(stale)}; run python schemas/generate.py", file=sys.stderr)
            return 1
        return 0
    generate(HERE)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
