"""The artist's seat in words and edges (issue 40's findings 7 and 9): every option has an artist's
label, tooltip and range as data (the panel's limits, the command line's check); Blender's error
lines name what the artist chose; the panel shows live's state and a legend no click edits; the
extension command's bad --output is one line; the manifest's Blender bound; register twice."""

from __future__ import annotations

import math
import os

import pytest

from blendsynth.options import JobOptions, RunFlags, SynthOptions, specs

STEPS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bpy_words_steps.py")
CHARACTERS = ("Ada", "Bram", "Cleo", "Dov", "Esme")
#: what an artist's words never hold: a flag, an option's field name, a formula's symbol, the paper
NOT_ARTISTS_WORDS = ("--", "n_k", "paper", "_")


def _not_artists(text: str) -> list[str]:
    return [w for w in NOT_ARTISTS_WORDS if w in text]


def test_every_option_on_the_command_line_has_an_artists_label_and_tooltip_naming_no_flag_field_or_formula():
    offered = [(name, spec) for _, name, _, spec in specs() if spec.flag]
    assert len(offered) > 20
    for name, spec in offered:
        assert spec.label and spec.tooltip, f"{name}: no label or tooltip for Blender's panel"
        assert not _not_artists(spec.label) and not _not_artists(spec.tooltip), (name, _not_artists(spec.label + spec.tooltip))
        assert spec.label[0].isupper() and not spec.tooltip.endswith("."), name  # Blender adds the tooltip's full stop
    labels = [spec.label for _, spec in offered]
    assert len(set(labels)) == len(labels)  # no two options look alike in the panel


def _number_options():
    return [
        (c, name, default, spec)
        for c, name, default, spec in specs()
        if isinstance(default, (int, float)) and not isinstance(default, bool)
    ]


def test_every_number_option_has_its_range_as_data_and_that_range_is_its_check():
    for _, name, default, spec in _number_options():
        lim = spec.limits
        assert lim is not None and spec.check == lim.check, name  # the check is the data's, not a closure of its own
        assert lim.check(default) is None, name
        assert lim.check(lim.min) is None and lim.check(lim.panel_min) is None, name
        if not lim.below_max and (math.isfinite(lim.panel_max) or lim.off == math.inf):
            assert lim.check(lim.panel_max) is None, name
        step = 1 if lim.whole else max(abs(lim.min) * 1e-3, 1e-12)
        below = lim.min - step if lim.off is None or lim.off >= lim.min else (lim.off + lim.min) / 2
        assert lim.check(int(below) if lim.whole else below), (name, below)
        if math.isfinite(lim.max):
            assert lim.check(lim.max * 2 + 1 if lim.whole else lim.max * 1.5), name
        assert lim.check(True) and lim.check(float("nan")), name  # never a bool, never nan
    with pytest.raises(ValueError, match="set_size must be a whole number from 1 to 6, got 7"):
        SynthOptions(set_size=7)
    with pytest.raises(ValueError, match="texture_resolution must be 0 \\(the characters' size\\) or a whole number from 16 to 8192"):
        JobOptions(texture_resolution=8)
    with pytest.raises(ValueError, match="threads must be a whole number from 1 to 256, got 257"):
        RunFlags(threads=257)
