"""The plugin API: a node declares typed ports and a ``Params`` model, and implements ``process``.

A stage::

    from pydantic import Field
    from nav_core.plugin import Plugin, PluginParams, Input, Output
    from schemas.messages import Image, Mask

    class Threshold(Plugin):
        '''Colour threshold (Tsalatsanis 2007, Eq. 1-3).'''

        class Params(PluginParams):
            space: str = Field("ycbcr", description="colour space")

        image = Input(Image)                 # fifo, bound 4, required
        mask = Output(Mask)

        def process(self, image: Image) -> dict:
            return {"mask": Mask(header=image.header, data=...)}

``process`` receives one keyword argument per input port (``None`` for an optional input with no
data yet) and returns a dict ``{output_port: message}`` (ports left out emit nothing) or ``None``.
It must not block or sleep: rates belong to the executor.

A source is a plugin with ``source = True``: the executor calls it once per tick (lockstep) or at
``rate_hz()`` (real time), with its inputs (typically ``latest`` feedback such as a velocity
command). A source ends its stream by raising :class:`EndOfStream`.

Lifecycle: ``__init__`` is cheap and pure (it only stores params); ``setup()`` opens hardware,
files and transports; ``teardown()`` must be idempotent and leave hardware safe (a motion sink
sends zero velocity). ``report(dir)`` may write files into a run's report directory and returns
keys for ``summary.json``.
"""

from __future__ import annotations

import errno
import inspect
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Annotated, Any, Callable, ClassVar, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from schemas.messages import Message
from schemas.numbers import non_finite_number

#: ``json_schema_extra`` key marking a params field as a path (see :func:`path_param`)
PATH_KIND = "navflow_path"


def path_param(default: Any = ..., *, description: str, kind: Literal["file", "glob"] = "file") -> Any:
    """A params field holding a path, relative to the file that sets it (:meth:`Context.resolve`).

    ``navflow check`` (and every run, before any node starts) reports one that names no file
    (``kind="file"``) or a glob that matches none (``kind="glob"``) at its YAML line.
    """
    return Field(default, description=description, json_schema_extra={PATH_KIND: kind})


def missing_path(value: str, kind: str, base: Path) -> str | None:
    """Why a path param's ``value`` (relative to ``base``) is unusable, or None when it is fine."""
    import glob

    p = Path(value).expanduser()
    full = p if p.is_absolute() else base / p
    # a relative path given on the command line (--set) is the pipeline folder's, not the shell's:
    # say so when it names something from the current directory
    here = Path.cwd() / p
    cwd_hint = "" if p.is_absolute() or Path.cwd().resolve() == Path(base).resolve() or \
        not (glob.glob(str(here)) if kind == "glob" else here.is_file()) else \
        f"; it does name {'files' if kind == 'glob' else 'a file'} from the current directory, but relative paths " \
        f"are the pipeline's folder's: give {str(here.resolve())!r}"
    if kind == "glob":
        if glob.glob(str(full)):
            return None
        return f"no file matches {value!r}" + ("" if p.is_absolute() else f" (relative to {base})") + cwd_hint
    if full.is_file():
        return None
    what = "is a directory, not a file" if full.is_dir() else "not found"
    hint = ""
    if not full.exists() and full.parent.is_dir():  # a typo: the nearest name in that folder
        from nav_core.errors import nearest_file

        near = nearest_file(full.name, [q.name for q in full.parent.iterdir() if q.is_file()])
        if near:
            hint = f"; did you mean {str(Path(value).with_name(near))!r}?"
    return f"file {value!r} {what}" + ("" if p.is_absolute() and p == full else f" (looked for {full})") + \
        (cwd_hint or hint)


def _odd(v: int) -> int:
    if v % 2 == 0:
        raise ValueError("must be odd: a window is centred on its pixel")
    return v


#: an int param that must be odd (a window's side: centred on its pixel, it has as many columns
#: each side); an even one was taken as the next odd, or failed inside a kernel at the first frame
OddInt = Annotated[int, AfterValidator(_odd)]


class PluginParams(BaseModel):
    """Base of every plugin's ``Params``: unknown keys are errors, values are frozen, NaN is refused."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @field_validator("*", mode="before")
    @classmethod
    def _not_nan(cls, v: Any, info: ValidationInfo) -> Any:
        # a NaN failed its bounds with "should be less than 1" (every comparison is false) or, with
        # no bounds, passed into the kernels (a goal of (nan, 1) is never reached); no param means
        # anything by it. Before the field's own validation, so it is the error named; the text
        # 'nan' counts only where the field takes no text (a file may be called nan)
        field = cls.model_fields.get(info.field_name or "")
        takes_text = field is not None and "str" in str(field.annotation)
        if _has_nan(v, text=not takes_text):
            raise ValueError("NaN is not a number a param can take")
        return v


def _has_nan(v: Any, text: bool) -> bool:
    """A NaN float anywhere in ``v`` (lists, tuples, dicts), or with ``text`` the string 'nan'."""
    if isinstance(v, (float, str)):
        x = non_finite_number(v, text)
        return x is not None and x != x
    if isinstance(v, (list, tuple)):
        return any(_has_nan(x, text) for x in v)
    if isinstance(v, dict):
        return any(_has_nan(x, text) for x in v.values())
    return False


class NoParams(PluginParams):
    """A plugin without parameters."""


class EndOfStream(Exception):
    """Raised by a source whose data is exhausted (end of a file, a replay, a folder)."""


class StopPipeline(Exception):
    """Raised by any node to end the run normally (goal reached, mission done)."""


class PluginDefinitionError(TypeError):
    """A plugin class is malformed (untyped port, process() not matching its inputs...)."""


Policy = Literal["fifo", "latest"]


@dataclass(frozen=True)
class Input:
    """An input port.

    Parameters
    ----------
    type : Message subclass accepted on this port.
    policy : ``"fifo"`` keeps up to ``depth`` messages (oldest dropped and counted); ``"latest"``
        keeps only the newest, is not consumed when read, does not trigger the node, and breaks
        cycles (feedback edges such as motion -> simulator must be ``latest``).
    depth : bound of a fifo queue.
    required : a node does not run until every required input has data.
    sync : name of a sync group; inputs in one group are delivered together, matched by the
        plugin's ``sync_by`` (``"seq"`` or ``"stamp"`` within ``sync_tolerance_ns``).
    encodings : the image encodings this port takes (``("bgr8",)`` for a colour stage), for an
        Image or StereoPair input; empty = any. Checked before the run against the producer's
        :meth:`Plugin.output_encoding` with its params (a camera set to ``grayscale: true``
        feeding a colour threshold is a validation error at this input, not a failure at tick 0).
    """

    type: type[Message]
    policy: Policy = "fifo"
    depth: int = 4
    required: bool = True
    sync: str | None = None
    description: str = ""
    name: str = ""
    encodings: tuple[str, ...] = ()


@dataclass(frozen=True)
class Output:
    """An output port carrying messages of ``type``."""

    type: type[Message]
    description: str = ""
    name: str = ""


@dataclass
class Context:
    """What a node may know about the run it is part of (never the other nodes)."""

    pipeline: str = ""
    node_id: str = ""
    robot: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    base_dir: Path = field(default_factory=Path.cwd)
    report_dir: Path | None = None
    executor: str = "lockstep"
    clock_ns: Callable[[], int] = lambda: 0
    tick_s: float | None = None  # the lockstep clock's period (s); None under the real-time executors
    #: the node's output ports that something consumes (a wired input, here or on another host);
    #: None = unknown or all (the executor taps every output, or the plugin runs outside a graph)
    consumed_outputs: frozenset[str] | None = None
    #: the node's input ports that are wired; None = unknown (the plugin runs outside a graph)
    connected_inputs: frozenset[str] | None = None
    #: a str param's value -> the folder of the file that set it (see :meth:`base_for`)
    param_dirs: dict[str, Path] = field(default_factory=dict)

    def consumes(self, port: str) -> bool:
        """Whether anything reads the output ``port`` (True when unknown): a source may skip
        producing an output nobody reads, e.g. the simulator's ground-truth renders."""
        return self.consumed_outputs is None or port in self.consumed_outputs

    def connected(self, port: str) -> bool:
        """Whether the input ``port`` is wired (True when unknown): ``check_params`` can tell a
        setting that needs an optional input from a missing wire."""
        return self.connected_inputs is None or port in self.connected_inputs

    def warn(self, message: str) -> None:
        """One warning line on stderr, ``navflow: warning: node '<id>': <message>``: something the
        run goes on after but the user should know (a recording that ends before its declared
        length). Errors are raised instead."""
        import sys

        print(f"navflow: warning: node '{self.node_id or '?'}': {message}", file=sys.stderr, flush=True)

    def profile(self, section: str, key: str, default: Any = None) -> Any:
        """``robot[section][key]`` of the robot profile, or ``default`` when absent (or null)."""
        sec = self.robot.get(section) if isinstance(self.robot, dict) else None
        value = sec.get(key) if isinstance(sec, dict) else None
        return default if value is None else value

    def setting(self, value: Any, section: str, key: str, param: str | None = None) -> Any:
        """A param if it is set (not None), else the robot profile's ``section.key``.

        Raises ValueError naming the node, the param and the profile key when neither is set.
        """
        if value is not None:
            return value
        found = self.profile(section, key)
        if found is None:
            raise ValueError(
                f"node {self.node_id or '?'}: parameter {param or key!r} is not set and the robot profile has no "
                f"{section}.{key}; set it in the node's params or in the robot profile"
            )
        return found

    def base_for(self, value: str | Path) -> Path:
        """The folder a relative path ``value`` of this node's params is relative to: that of the
        file that set the param (an included file, an overlay), else the pipeline file's."""
        return self.param_dirs.get(str(value), self.base_dir)

    def resolve(self, path: str | Path) -> Path:
        """A param's path, relative to the folder of the file that set it (:meth:`base_for`)."""
        p = Path(path).expanduser()
        return p if p.is_absolute() else (self.base_for(path) / p)


#: errors a write or a flush raises without a file name (full, quota, read-only, I/O, too large)
_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO, errno.EFBIG})


class ReportLog:
    """The report files one run wrote through :func:`report_file` (``nav_core.run`` opens one per
    run): ``summary.json`` lists them, and only they are what a later run into the directory
    clears."""

    def __init__(self) -> None:
        import threading

        self._lock = threading.Lock()
        self.paths: list[Path] = []

    def add(self, path: Path) -> None:
        with self._lock:
            self.paths.append(path)


#: the log of the run writing its report now (None outside a run)
REPORT_LOG: list[ReportLog | None] = [None]


@contextmanager
def report_file(path: str | Path, mode: str = "w", **open_kw: Any) -> Iterator[IO]:
    """Open ``path`` for a report, atomically: the data goes to ``<path>.tmp``, which replaces
    ``path`` only when the block ends without an exception, and is removed when it raises. A run
    that fails while writing leaves the previous file (or none), never a half-written one. A disk
    that refuses (full, read-only, a folder that is not one) raises an ``OSError`` naming
    ``path``; the run's ``summary.json`` lists every file written this way (``files``).

    >>> with report_file(Path(tmp) / "log.jsonl") as f:  # doctest: +SKIP
    ...     f.write("{}\\n")
    """
    if mode not in ("w", "wb"):  # "a" would silently become "replace with only the new data"
        raise ValueError(f"report_file writes a whole file: mode 'w' or 'wb', not {mode!r}")
    if mode == "w":
        open_kw.setdefault("encoding", "utf-8")
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, mode, **open_kw) as f:
            yield f
        tmp.replace(path)
    except OSError as e:
        _discard(tmp)
        # the report's own file (its open, write, flush or replace): say which; any other OSError of
        # the block (reading an input, say) stays as it was
        if e.errno is not None and (e.filename in (str(tmp), str(path))
                                    or (e.filename is None and e.errno in _WRITE_ERRNOS)):
            raise OSError(e.errno, f"cannot write {path}: {e.strerror or e}") from e  # (errno picks the subclass)
        raise
    except BaseException:
        _discard(tmp)
        raise
    log = REPORT_LOG[0]
    if log is not None:
        log.add(path)


def _discard(tmp: Path) -> None:
    """Remove a report's temporary file, if there is one to remove (its folder may not even be one)."""
    try:
        tmp.unlink(missing_ok=True)
    except OSError:
        pass


class Plugin:
    """Base class of every node (stage, source or sink)."""

    Params: ClassVar[type[PluginParams]] = NoParams
    source: ClassVar[bool] = False
    sync_by: ClassVar[Literal["seq", "stamp"]] = "seq"
    sync_tolerance_ns: ClassVar[int] = 0
    inputs: ClassVar[dict[str, Input]] = {}
    outputs: ClassVar[dict[str, Output]] = {}
    #: messages this node took from its inputs and then discarded itself (a recorder past its
    #: ``keep``): summary.json counts them in the node's ``dropped``, and apart as ``dropped_by_node``
    dropped_by_node: int = 0

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        ins = dict(getattr(cls, "inputs", {}))
        outs = dict(getattr(cls, "outputs", {}))
        for name, val in list(vars(cls).items()):
            if isinstance(val, Input):
                ins[name] = Input(**{**val.__dict__, "name": name})
            elif isinstance(val, Output):
                outs[name] = Output(**{**val.__dict__, "name": name})
        cls.inputs = ins
        cls.outputs = outs

    def __init__(self, params: PluginParams | dict | None = None, context: Context | None = None):
        if params is None or isinstance(params, dict):
            params = self.Params(**(params or {}))
        self.params = params
        self.ctx = context or Context()

    # lifecycle ---------------------------------------------------------------------------------
    def setup(self) -> None:
        """Open hardware, files, transports. Called once before the first ``process``."""

    def process(self, **inputs: Message | None) -> dict[str, Message] | None:
        raise PluginDefinitionError(f"{type(self).__name__} does not implement process()")

    def teardown(self) -> None:
        """Release resources; must be idempotent and leave actuators stopped."""

    def rate_hz(self) -> float:
        """Rate of a source under the real-time executor."""
        return float(getattr(self.params, "rate_hz", 10.0))

    def outcome(self) -> dict[str, Any]:
        """Keys for summary.json and the run's last line that need no files (a simulator's goal
        reached and collisions), with or without ``--report``; called after the run, only if this
        node's ``setup()`` returned. ``report()`` may return the same keys."""
        return {}

    def report(self, report_dir: Path) -> dict[str, Any]:
        """Write this node's report files into ``report_dir`` (with :func:`report_file`); return
        keys for summary.json. Called after the run, only if this node's ``setup()`` returned."""
        return {}

    @classmethod
    def output_encoding(cls, port: str, params: PluginParams) -> str | None:
        """The image encoding (``"bgr8"``, ``"mono8"``) that output ``port`` gives with ``params``,
        when it is known before the run; None = unknown or any (the default). Checked against the
        consumers' :attr:`Input.encodings`."""
        return None

    @classmethod
    def check_params(cls, params: PluginParams, ctx: Context) -> list[tuple[str, str]]:
        """Problems a run would meet, found before anything runs (``navflow check``), as
        ``(param, message)`` pairs. The default checks every :func:`path_param` field; a plugin may
        extend it (the simulator validates its world file). Must be cheap and touch no hardware.
        A problem with a robot-profile value the plugin reads names it ``"robot.<section>.<key>"``
        (e.g. ``"robot.camera.rig"``): it is then reported where the pipeline, or a ``--set``, gives
        the profile, not at the node. A message may be a :class:`nav_core.errors.Problem` with its own
        mark: a problem inside a file the param names (the simulator's world), reported at its line
        in that file."""
        found = []
        for name, f in type(params).model_fields.items():
            extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
            value = getattr(params, name)
            if PATH_KIND in extra and isinstance(value, str):
                why = missing_path(value, str(extra[PATH_KIND]), ctx.base_for(value))
                if why:
                    found.append((name, why))
        return found


def check_plugin_class(cls: Any) -> list[str]:
    """Problems with a plugin class (empty if it is well formed)."""
    problems: list[str] = []
    if not (isinstance(cls, type) and issubclass(cls, Plugin)):
        return [f"{cls!r} is not a navflow Plugin subclass"]
    if not (isinstance(cls.Params, type) and issubclass(cls.Params, BaseModel)):
        problems.append("Params is not a pydantic model")
    elif not issubclass(cls.Params, PluginParams) and cls.Params.model_config.get("extra") != "forbid":
        # pydantic's default ignores unknown keys: a misspelt param would be dropped without a word
        problems.append("Params must subclass nav_core.plugin.PluginParams (or forbid extra keys: a pydantic "
                        "model that ignores unknown keys drops a misspelt param without a word)")
    for kind, ports in (("input", cls.inputs), ("output", cls.outputs)):
        for name, port in ports.items():
            if not (isinstance(port.type, type) and issubclass(port.type, Message)):
                problems.append(f"{kind} port {name!r} is not typed with a message model")
    if cls.process is Plugin.process:
        problems.append("process() is not implemented")
    else:
        sig = inspect.signature(cls.process)
        params = [p for p in sig.parameters.values() if p.name != "self"]
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            names = {p.name for p in params}
            missing = set(cls.inputs) - names
            extra = {p.name for p in params if p.default is p.empty} - set(cls.inputs)
            if missing:
                problems.append(f"process() lacks parameters for inputs {sorted(missing)}")
            if extra:
                problems.append(f"process() requires {sorted(extra)} which are not input ports")
    for name, port in cls.inputs.items():
        if port.policy == "fifo" and port.depth < 1:
            problems.append(f"input {name!r}: fifo depth must be >= 1")
    return problems
