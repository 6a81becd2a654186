#!/usr/bin/env bash
# The README's first command: set up, then synthesize a new character from the
# bundled sample stages. The result lands in out/NewCharacter.usdc.
source "$(dirname "$0")/env.sh"
mkdir -p out
blendsynth synth \
    --target sample_stages/sculpt.usdc \
    --training sample_stages/Ada.usdc sample_stages/Bram.usdc sample_stages/Cleo.usdc \
               sample_stages/Dov.usdc sample_stages/Esme.usdc \
    --output out/NewCharacter.usdc \
    --report out/NewCharacter.report.json "$@"
echo "result: $(pwd)/out/NewCharacter.usdc (report: out/NewCharacter.report.json)"
