"""An airframe as TOML text (layer 1): what :func:`load_airframe` reads back.

:func:`airframe_to_toml` writes :func:`airframe_to_dict`'s canonical SI dict: scalars
and arrays as TOML values (floats with ``repr``, so every digit round-trips), dicts as
tables, lists of dicts as arrays of tables (``[[rotors]]``), nested tables dotted
(``[propulsion.motor]``).
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Sequence

from copterlab.airframe.loader import airframe_to_dict
from copterlab.airframe.model import Airframe
from copterlab.errors import InputError


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):  # numpy scalars too: written as Python floats
        v = float(v)
        if not math.isfinite(v):
            raise InputError(f"airframe TOML: a non-finite number ({v!r}) cannot be written")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise InputError(f"airframe TOML: cannot write a {type(v).__name__}")


def _is_table_list(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _table(d: dict, prefix: str, lines: list[str]) -> None:
    for k, v in d.items():
        if not isinstance(v, dict) and not _is_table_list(v):
            lines.append(f"{k} = {_value(v)}")
    for k, v in d.items():
        name = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            lines += ["", f"[{name}]"]
            _table(v, name, lines)
        elif _is_table_list(v):
            for item in v:
                lines += ["", f"[[{name}]]"]
                _table(item, name, lines)


def airframe_to_toml(af: Airframe, *, header: Sequence[str] = ()) -> str:
    """The TOML text of ``af`` (``header`` lines as ``#`` comments first)."""
    lines = [f"# {h}" for h in header]
    _table(airframe_to_dict(af), "", lines)
    return "\n".join(lines) + "\n"
