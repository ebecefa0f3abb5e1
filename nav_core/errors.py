"""User-facing errors: every one names a place (file:line:col, the node, the field)."""

from __future__ import annotations

from dataclasses import dataclass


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
        self.problems = list(problems)
        n = len(self.problems)
        head = f"{n} problem{'s' if n != 1 else ''} in pipeline"
        super().__init__(head + "\n" + "\n".join(str(p) for p in self.problems))


class RunError(Exception):
    """The run stopped abnormally (a node failed, a producer was lost): CLI exit code 1."""

    exit_code = 1
