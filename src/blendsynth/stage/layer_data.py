"""What a layer's custom data holds (blendsynth's provenance) and the JSON it comes from and goes to.

The job hands the stage its provenance as JSON-ready data (``JSONObject``: the stage never imports the
job's records); ``to_vt_dictionary`` turns it into what a VtDictionary holds, ``json_ready`` turns a
VtDictionary read back into JSON-ready Python.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TypeAlias, cast

import numpy as np
from pxr import Vt

#: A value of JSON as Python holds it: what ``json.dumps`` writes and ``json.loads`` reads.
JSONValue: TypeAlias = str | int | float | bool | None | Sequence["JSONValue"] | Mapping[str, "JSONValue"]
#: A JSON object (a record's ``to_json()``, a report, the provenance).
JSONObject: TypeAlias = Mapping[str, JSONValue]


def to_vt_dictionary(value: JSONValue) -> JSONValue:
    """JSON-ready data -> what a VtDictionary holds (homogeneous lists become typed arrays; None an empty string)."""
    if isinstance(value, Mapping):
        return {str(k): to_vt_dictionary(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        if all(isinstance(v, str) for v in value):
            return Vt.StringArray(list(value))
        if all(isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) for v in value):
            return Vt.DoubleArray([float(v) for v in value])
        return Vt.StringArray([str(v) for v in value])
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if value is None:
        return ""
    return value


def json_ready(value: JSONValue) -> JSONValue:
    """VtDictionary contents (as pxr hands them out: Vt arrays, numpy scalars) -> JSON-ready Python."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)) or type(value).__module__.startswith("pxr.Vt"):
        try:
            return [json_ready(v) for v in cast(Sequence[JSONValue], value)]  # (a Vt array is a sequence; pxr has no stubs)
        except TypeError:
            return str(value)
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value
