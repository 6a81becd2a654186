"""Build sample_stages/textured/: the five sample characters wearing procedural skins.

    python sample_stages/build_textured.py

Each ``textured/<Name>.usda`` sublayers ``../<Name>.usdc`` (the geometry and
expressions, unchanged) and binds its face a UsdPreviewSurface material reading
``textured/tex/<Name>_{diffuseColor,normal,roughness}.png`` (256 x 256, 8 bits):
a base tone of its own with pores and freckles at its own scales (the procedural
skins of ``tests/procedural.py``, which ``bench/skin.py`` measures against). The
quick start synthesizes from these, so its result wears a composed skin.
"""

from __future__ import annotations

import importlib.util
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
TESTS = os.path.join(os.path.dirname(HERE), "tests")
NAMES = ("Ada", "Bram", "Cleo", "Dov", "Esme")
SIZE = 256


def _load(name: str):
    """A module of tests/ by its path (the fixtures are not part of the package)."""
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, os.path.join(TESTS, f"{name}.py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def main() -> int:
    import blendsynth.stage  # noqa: F401  (the schemas: the sample characters carry none, but the helpers may)

    procedural, helpers = _load("procedural"), _load("usd_helpers")
    out = os.path.join(HERE, "textured")
    os.makedirs(out, exist_ok=True)
    for k, name in enumerate(NAMES):
        diffuse, normal, rough, tone, _ = procedural.skin_character(k, SIZE)
        helpers.textured_character(
            os.path.join(HERE, f"{name}.usdc"),
            os.path.join(out, f"{name}.usda"),
            tone,
            pixels=(diffuse, normal, rough),
            roughness_ext=".png",
        )
        print(f"wrote textured/{name}.usda")
    return 0


if __name__ == "__main__":
    sys.exit(main())
