"""
Strict JSON for every file and ``--json`` output: NaN and ±inf are written as ``null``.

``json.dumps`` writes ``NaN`` and ``Infinity`` by default, which JSON (RFC 8259) does not
have and strict parsers (``jq``, JavaScript's ``JSON.parse``) refuse. A value that is not a
finite number (an r.m.s. of no samples, a ratio of zero) becomes ``null``, numpy arrays and
scalars become lists and numbers, and :func:`dumps` refuses anything left non-finite.
"""

from __future__ import annotations

import json
import math
from typing import Any, Mapping

import numpy as np


def json_safe(value: Any) -> Any:
    """Return ``value`` with NaN/inf as None, numpy arrays as lists, numpy scalars as numbers."""
    if isinstance(value, Mapping):
        return {key: json_safe(item) for key, item in value.items()}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [json_safe(item) for item in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value: Any, indent: int | None = 1) -> str:
    """Return ``value`` as strict JSON text (see :func:`json_safe`)."""
    return json.dumps(json_safe(value), indent=indent, allow_nan=False)
