#!/usr/bin/env bash
# The README's first command: set up, then synthesize a new character from the
# bundled sample stages (the five characters wearing their skins). The result
# lands in out/NewCharacter.usdc, its composed textures in out/NewCharacter_textures/.
source "$(dirname "$0")/env.sh"
mkdir -p out
blendsynth synth \
    --target sample_stages/sculpt.usdc \
    --training sample_stages/textured/Ada.usda sample_stages/textured/Bram.usda sample_stages/textured/Cleo.usda \
               sample_stages/textured/Dov.usda sample_stages/textured/Esme.usda \
    --output out/NewCharacter.usdc \
    --report out/NewCharacter.report.json "$@"
echo "result: $(pwd)/out/NewCharacter.usdc (textures: out/NewCharacter_textures/, report: out/NewCharacter.report.json)"
