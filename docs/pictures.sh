#!/usr/bin/env bash
# The README's and docs/reference.md's pictures of the quick start's result:
# docs/images/contact_sheet_textured.png (the sculpt, the result wearing its composed skin, the
# five training characters) and docs/images/composition.png (which character is where). Runs the
# quick start (scripts/demo.sh), then `blendsynth preview` of its result. Re-run it when a change
# alters the quick start's result (scripts/same_bytes.py says whether it did).
# docs/blender_picture.py makes the third picture, docs/images/blender.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/demo.sh --quiet
source .venv/bin/activate
sheets="$(mktemp -d)"
trap 'rm -rf "$sheets"' EXIT
blendsynth preview out/NewCharacter.usdc --out "$sheets" --quiet
cp "$sheets/contact_sheet.png" docs/images/contact_sheet_textured.png
cp "$sheets/composition.png" docs/images/composition.png
echo "docs/images/contact_sheet_textured.png and docs/images/composition.png rewritten from out/NewCharacter.usdc"
