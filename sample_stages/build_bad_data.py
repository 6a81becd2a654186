"""Bad data that must be refused (sample_stages/bad/), small text layers over the sample characters.

    python sample_stages/build_bad_data.py

Each file breaks one rule; ``synth`` refuses it with one line naming file, prim
and value, and ``validate`` finds the same problem (``tests/test_bad_data.py``).
"""

from __future__ import annotations

import os

HERE = os.path.dirname(os.path.abspath(__file__))
BAD = os.path.join(HERE, "bad")

HEADER = """#usda 1.0
(
    defaultPrim = "{root}"
    metersPerUnit = {mpu}
    upAxis = "{up}"{extra}
)
"""


def character(name, body="", root="Ada", mpu="0.01", up="Y", extra=""):
    """Ada, sublayered (so this layer's own metadata is the character's), with ``body`` over her."""
    sub = extra if "subLayers" in extra else "\n    subLayers = [@../Ada.usdc@]"
    text = HEADER.format(root=root, mpu=mpu, up=up, extra=sub)
    if "subLayers" in extra:  # a broken sublayer list: Ada by reference instead
        text += f'\ndef SkelRoot "{root}" (\n    prepend references = @../Ada.usdc@</Ada>\n)\n{{\n{body}}}\n'
    else:
        text += f'\nover "{root}"\n{{\n{body}}}\n'
    with open(os.path.join(BAD, name), "w") as f:
        f.write(text)


def inbetween(weight):
    return f"""    over "Face"
    {{
        over "jawOpen"
        {{
            uniform point3f[] inbetweens:half (
                weight = {weight}
            )
        }}
    }}
"""


def main() -> int:
    character("missing_sublayer.usda", extra="\n    subLayers = [@./no_such_layer.usda@]")
    character("sublayer_cycle.usda", extra="\n    subLayers = [@./sublayer_cycle_b.usda@]")
    with open(os.path.join(BAD, "sublayer_cycle_b.usda"), "w") as f:
        f.write("#usda 1.0\n(\n    subLayers = [@./sublayer_cycle.usda@]\n)\n")
    character("inbetween_weight_zero.usda", inbetween("0"))
    character("inbetween_weight_one.usda", inbetween("1"))
    character("inbetween_weight_inf.usda", inbetween("inf"))
    character("inbetween_weight_nan.usda", inbetween("nan"))
    character("meters_per_unit_zero.usda", mpu="0")
    character("meters_per_unit_negative.usda", mpu="-0.01")
    character("up_axis_x.usda", up="X")
    character(
        "repeated_point_indices.usda",
        """    over "Face"
    {
        over "eyeBlink_L"
        {
            uniform int[] pointIndices = [5, 17, 17]
            vector3f[] offsets = [(0, 0.1, 0), (0, 0.2, 0), (0, 0.3, 0)]
        }
    }
""",
    )
    character(
        "nan_offsets.usda",
        """    over "Face"
    {
        over "eyeBlink_L"
        {
            uniform int[] pointIndices = [5, 17]
            vector3f[] offsets = [(0, nan, 0), (0, 0.2, 0)]
        }
    }
""",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
