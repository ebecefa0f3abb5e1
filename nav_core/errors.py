"""User-facing errors: every one names a place (file:line:col, the node, the field)."""

from __future__ import annotations

import difflib
import typing
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Mark:
    """A place in a source file (1-based line and column, as editors show them)."""

    file: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


@dataclass(frozen=True)
class Problem:
    """One problem found in a pipeline, formatted ``file:line:col: node 'id' field: message``."""

    mark: Mark | None
    message: str
    node: str | None = None
    field: str | None = None

    def __str__(self) -> str:
        where = f"{self.mark}: " if self.mark else ""
        who = f"node '{self.node}' " if self.node else ""
        what = f"{self.field}: " if self.field else ""
        return f"{where}{who}{what}{self.message}"


class PipelineError(Exception):
    """One or more problems in a pipeline definition (CLI exit code 2)."""

    exit_code = 2

    def __init__(self, problems: list[Problem]):
        # in the order an editor shows them: per file (in the order the files first come up), by
        # line and column; problems without a place keep their order, after the placed ones
        files: dict[str, int] = {}
        for p in problems:
            if p.mark is not None:
                files.setdefault(p.mark.file, len(files))
        self.problems = sorted(problems, key=lambda p: (1, 0, 0, 0) if p.mark is None
                               else (0, files[p.mark.file], p.mark.line, p.mark.col))
        n = len(self.problems)
        head = f"{n} problem{'s' if n != 1 else ''} in pipeline"
        super().__init__(head + "\n" + "\n".join(str(p) for p in self.problems))


class RunError(Exception):
    """The run stopped abnormally (a node failed, a producer was lost): CLI exit code 1."""

    exit_code = 1


def nearest(name: str, choices) -> str | None:
    """The choice closest to a misspelt ``name`` (difflib's ratio >= 0.6), or None: the one place
    navflow picks what "did you mean ...?" names."""
    near = difflib.get_close_matches(name, list(choices), n=1)
    return near[0] if near else None


def nearest_file(name: str, names) -> str | None:
    """The file name among ``names`` closest to a misspelt file ``name``, or None. Whole names are
    too alike to go by :func:`nearest` (a shared ``.yaml`` made 'negrate.yaml' "close" to
    'nowhere.yaml'): the stems are compared, with a stricter ratio (>= 0.7), among the names of
    ``name``'s suffix (and any of the same stem: 'w.yml' for 'w.yaml')."""
    from pathlib import PurePath

    want = PurePath(name)
    stems: dict[str, str] = {}
    for n in sorted(names, key=lambda n: PurePath(n).suffix.lower() != want.suffix.lower()):
        q = PurePath(n)
        if q.suffix.lower() == want.suffix.lower() or q.stem == want.stem:
            stems.setdefault(q.stem, n)
    near = difflib.get_close_matches(want.stem, list(stems), n=1, cutoff=0.7)
    return stems[near[0]] if near else None


def validation_message(err: dict[str, Any], model: type | None = None) -> str:
    """One pydantic error (an item of ``ValidationError.errors()``) as navflow words it, for the
    pipeline, node params and every YAML file validated against a model. An unknown field names
    the nearest field of ``model`` at that level when one is close ("did you mean 'hfov_rad'?")."""
    loc = tuple(str(x) for x in err["loc"])
    if err["type"] == "extra_forbidden":
        near = nearest(loc[-1], fields_at(model, loc[:-1])) if model is not None and loc else None
        hint = f"did you mean {near!r}?" if near else "check the spelling"
        return f"unknown field (not in the model); {hint}"
    if err["type"] == "missing":
        return "field required"
    msg = err["msg"]
    if err["type"] == "value_error":  # a model's own validator: its words, without pydantic's prefix
        msg = msg.removeprefix("Value error, ")
    if "input" in err and not isinstance(err["input"], (dict, list)):
        return f"{msg} (got {err['input']!r})"
    return msg


def validation_errors_text(exc: Any) -> str:
    """A pydantic ``ValidationError`` as one line, ``field.path: message`` per error joined by
    ``; `` (a model validator's own words without pydantic's "Value error, " prefix)."""
    parts = []
    for err in exc.errors():
        msg = err["msg"].removeprefix("Value error, ") if err["type"] == "value_error" else err["msg"]
        got = err.get("input")
        if isinstance(got, (str, int, float, bool)) and err["type"] not in ("missing", "extra_forbidden"):
            text = repr(got)
            msg += f" (got {text if len(text) <= 60 else text[:57] + '...'})"  # what was received, in short
        loc = ".".join(str(x) for x in err["loc"])
        parts.append(" ".join((f"{loc}: {msg}" if loc else msg).split()))
    return "; ".join(parts)


def exception_text(exc: BaseException) -> str:
    """An exception as one line, ``Type: message``, for the run's last line and every failure it
    names: a node's code may raise anything, and a pydantic ``ValidationError`` (a message built
    with a wrong field) is four lines of pydantic's by itself; its errors are given as
    :func:`validation_errors_text` words, and any other message's line breaks are folded."""
    from pydantic import ValidationError

    if isinstance(exc, ValidationError):
        text = validation_errors_text(exc)
        return f"ValidationError: {text}" if text.startswith(f"{exc.title}: ") else f"ValidationError: {exc.title}: {text}"
    return " ".join(f"{type(exc).__name__}: {exc}".split())


def fields_at(model: type, loc: tuple[str, ...]) -> list[str]:
    """The field names of the pydantic model reached from ``model`` along ``loc`` (through
    optional fields, lists and dicts of models; ``[]`` where the path cannot be followed)."""
    ann: Any = model
    for key in loc:
        ann = _unwrap(ann)
        if _is_model(ann):
            f = ann.model_fields.get(key) or next((f for f in ann.model_fields.values() if f.alias == key), None)
            ann = f.annotation if f is not None else None
        elif typing.get_origin(ann) is tuple:
            args = typing.get_args(ann)  # tuple[X, ...] or tuple[A, B, ...] indexed by position
            fixed = not (len(args) == 2 and args[1] is Ellipsis)
            ann = (args[int(key)] if key.isdigit() and int(key) < len(args) else None) if fixed else args[0]
        elif typing.get_origin(ann) in (list, dict):
            args = typing.get_args(ann)
            ann = args[-1] if args else None
        else:
            return []
    ann = _unwrap(ann)
    return [f.alias or name for name, f in ann.model_fields.items()] if _is_model(ann) else []


def _is_model(ann: Any) -> bool:
    from pydantic import BaseModel

    return isinstance(ann, type) and issubclass(ann, BaseModel)


def _unwrap(ann: Any) -> Any:
    """``X`` of ``X | None`` / ``Optional[X]`` / ``Annotated[X, ...]`` (a model or container first)."""
    while typing.get_origin(ann) in (typing.Union, typing.Annotated) or type(ann).__name__ == "UnionType":
        args = [a for a in typing.get_args(ann) if a is not type(None)]
        models = [a for a in args if _is_model(a)]
        containers = [a for a in args if typing.get_origin(a) in (list, tuple, dict)]
        ann = (models or containers or args or [None])[0]
    return ann
