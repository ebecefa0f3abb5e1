"""pydantic v2 field type for numpy arrays with dtype and shape checks.

Usage::

    from schemas.ndarray import NDArray
    class Image(Message):
        data: NDArray["uint8", (None, None, 3)]       # H x W x 3
        depth: NDArray["float32", (None, None)]        # H x W

``None`` in a shape means "any length"; a tuple of shapes means "any of these" (for example a mono
or a colour image). Arrays are stored as given (no copy) when they already have the right dtype;
a list or an array of another dtype is converted when it is of the same kind (``same_kind``: ints to
ints, floats to floats, not float to int) and, for a narrower integer type, only if every value fits
(a 16-bit frame's 300 would have wrapped to 44 in a uint8 Image); a float value beyond the target's
range (1e40 as float32) is refused too. Narrowing a float's precision (float64 to float32) is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from pydantic import GetCoreSchemaHandler, GetJsonSchemaHandler
from pydantic_core import core_schema

Shape = tuple[int | None, ...]

#: validation context of ``nav_core.codec``'s decoder for a cached layout: its arrays (dtype and
#: shape fixed by the layout) passed :meth:`ArraySpec.check` when the layout was first decoded
TRUSTED_ARRAYS: dict[str, bool] = {"navflow_trusted_arrays": True}


def _check_fits(arr: np.ndarray, want: np.dtype) -> None:
    """A narrowing cast keeps every value: integers within ``want``'s range, finite floats finite."""
    if want.kind in "iu" and arr.dtype.kind in "iub":
        info = np.iinfo(want)
        lo, hi = arr.min(), arr.max()
        if lo < info.min or hi > info.max:
            raise ValueError(f"array values {lo}..{hi} ({arr.dtype}) do not fit {want} ({info.min}..{info.max})")
    elif want.kind == "f" and arr.dtype.kind == "f":
        big = np.finfo(want).max
        lo, hi = arr.min(), arr.max()  # two reductions; the finite-only pass only when one is beyond
        if lo < -big or hi > big:
            finite = arr[np.isfinite(arr)]  # an inf stays inf: no loss
            if finite.size and (finite.min() < -big or finite.max() > big):
                raise ValueError(f"array values beyond +-{big:.3g} ({arr.dtype}) would become inf as {want}")


@dataclass(frozen=True)
class ArraySpec:
    """dtype and allowed shapes of an array field."""

    dtype: str
    shapes: tuple[Shape, ...]

    def describe(self) -> str:
        def one(s: Shape) -> str:
            return "(" + ", ".join("N" if d is None else str(d) for d in s) + ")"

        return f"{self.dtype} {' or '.join(one(s) for s in self.shapes)}"

    def __post_init__(self) -> None:
        object.__setattr__(self, "_want", np.dtype(self.dtype))

    def check(self, value: Any) -> np.ndarray:
        arr = value if isinstance(value, np.ndarray) else np.asarray(value)
        want = self._want
        if arr.dtype != want:
            if arr.size and not np.can_cast(arr.dtype, want, casting="same_kind"):
                raise ValueError(f"array dtype {arr.dtype} cannot be stored as {want}")
            if arr.size and not np.can_cast(arr.dtype, want, casting="safe"):
                _check_fits(arr, want)
            arr = arr.astype(want)
        for s in self.shapes:
            if arr.ndim == len(s) and all(d is None or d == n for d, n in zip(s, arr.shape)):
                return arr
        raise ValueError(f"array shape {arr.shape} does not match {self.describe()}")

    def _validate(self, value: Any, info: core_schema.ValidationInfo) -> np.ndarray:
        """The pydantic validator: :meth:`check`, skipped for arrays of a decoded wire layout that
        was checked once already (``context`` is :data:`TRUSTED_ARRAYS`, set by the codec only)."""
        if info.context is TRUSTED_ARRAYS and type(value) is np.ndarray:
            return value
        return self.check(value)

    # pydantic hooks ---------------------------------------------------------------------------
    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler):
        return core_schema.with_info_plain_validator_function(
            self._validate,
            serialization=core_schema.plain_serializer_function_ser_schema(
                lambda a: a.tolist(), when_used="json"
            ),
        )

    def __get_pydantic_json_schema__(self, schema, handler: GetJsonSchemaHandler):
        return {"type": "array", "description": f"numpy array, {self.describe()}"}


class _NDArrayFactory:
    """``NDArray[dtype, shape]`` or ``NDArray[dtype, (shape1, shape2)]``."""

    def __getitem__(self, item: tuple[str, Any]) -> Any:
        dtype, shape = item
        if shape and isinstance(shape[0], tuple):
            shapes = tuple(tuple(s) for s in shape)
        else:
            shapes = (tuple(shape),)
        return Annotated[np.ndarray, ArraySpec(str(np.dtype(dtype)), shapes)]


NDArray = _NDArrayFactory()


def array_spec(annotation: Any) -> ArraySpec | None:
    """The ArraySpec of an ``NDArray[...]`` annotation, or None."""
    for meta in getattr(annotation, "__metadata__", ()):
        if isinstance(meta, ArraySpec):
            return meta
    return None
