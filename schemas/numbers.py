"""What counts as a NaN or an infinity in a value read from YAML, for every model that refuses them."""

from __future__ import annotations

import math
from typing import Any


def non_finite_number(v: Any, text: bool = True) -> float | None:
    """The NaN or infinity ``v`` stands for, or None.

    ``v`` is a float, or with ``text`` a string: YAML 1.1 reads only ``.nan`` / ``.inf`` as numbers
    and leaves ``nan``, ``inf``, ``-Infinity`` as text, which pydantic then turns into the float
    (so a check of floats alone lets them through). Leave ``text`` off for a field that takes text
    (a file may be called ``nan``).

    Examples
    --------
    >>> non_finite_number(float("inf")), non_finite_number("-Infinity"), non_finite_number("nan", text=False)
    (inf, -inf, None)
    >>> non_finite_number(".NaN") != non_finite_number(".NaN")  # a NaN
    True
    """
    if isinstance(v, float):
        return None if math.isfinite(v) else v
    if text and isinstance(v, str):
        s = v.strip().lower()
        word = s.lstrip("+-").removeprefix(".")
        if word in ("nan", "inf", "infinity") and s.lstrip("+-") in (word, "." + word):
            return math.nan if word == "nan" else (-math.inf if s.startswith("-") else math.inf)
    return None
