"""Load pipeline YAML into plain data while keeping every value's file:line:col.

``load_document(path, overrides)`` returns a :class:`Document`: the merged data (after ``include:``
and ``--set`` overrides) and ``marks``, a map from a key path such as ``("nodes", "cam", "params",
"fps")`` to the :class:`~nav_core.errors.Mark` of that value (or of its key, for mappings).

Includes: ``include: [base.yaml, ...]`` (paths relative to the including file) are loaded first, in
order, and the including file's mapping is deep-merged on top (mappings merge, everything else is
replaced). A key set to ``null`` removes what the included file gave it (a node, an input, a param).

Overrides: ``--set a.b.c=value`` parses ``value`` as YAML and sets it at that path. A first
component that is a node id is read as ``nodes.<id>``, so ``--set threshold.params.space=hsi``
works.
"""

from __future__ import annotations

import re
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from nav_core.errors import Mark, PipelineError, Problem, nearest

KeyPath = tuple[str, ...]


@dataclass
class Document:
    data: dict[str, Any]
    marks: dict[KeyPath, Mark] = field(default_factory=dict)
    path: Path | None = None
    files: list[Path] = field(default_factory=list)
    #: problems found while loading that validation reports with its own (malformed ``--set`` items:
    #: the other overrides still apply, so every mistake of one command line is named at once)
    pending: list[Problem] = field(default_factory=list)
    #: where a ``--set ...=null`` removed a node or a wire: a problem the removal causes (a required
    #: input left unconnected) is reported there, not where the node was written
    removed: dict[KeyPath, Mark] = field(default_factory=dict)

    def dir_of(self, *path: str) -> Path | None:
        """The folder of the file that set the value at ``path`` (an included file, an overlay), so a
        relative path in it means what it meant where it was written; None for a ``--set`` value
        or a value without a mark (those are relative to the top-level pipeline's folder)."""
        m = self.marks.get(tuple(path))
        if m is None:
            return None
        f = Path(m.file)
        return f.resolve().parent if f.is_file() else None

    def mark(self, *path: str) -> Mark | None:
        """The mark of ``path``, or of its nearest ancestor that has one."""
        p = tuple(path)
        while p:
            if p in self.marks:
                return self.marks[p]
            p = p[:-1]
        return self.marks.get((), None)


class _Loader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys (a common silent YAML mistake) and reads exponent
    notation without a dot (``1e1``, ``2E-3``) as a number, as YAML 1.2 and JSON do: YAML 1.1 (PyYAML)
    wants ``1.0e+1`` and read ``1e1`` as a string, so ``arena: {length_m: 1e1}`` was refused as
    "expected a length" while ``clock.rate_hz: 1e300`` passed (pydantic converts the string).

    Composing counts what the aliases expand to (every ``*name`` is constructed again in full):
    a recursive alias (``a: &a [*a]``), nesting deeper than :data:`MAX_DEPTH` levels or a document
    that expands past :data:`MAX_NODES` nodes (a "billion laughs" of nested aliases) is refused at
    the alias or node that crosses the limit. Without it they ended in a RecursionError with no
    file:line, or took minutes and gigabytes of memory."""

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self._depth = 0  # the level of the node being composed
        self._reach = 0  # the deepest level the current node reaches, aliases expanded
        self._total = 0  # nodes so far, aliases expanded
        self._open: set[str] = set()  # anchors whose node is being composed
        self._anchored: dict[str, tuple[int, int]] = {}  # anchor -> (its nodes, its height), expanded

    def _grow(self, nodes: int, reach: int, mark: yaml.Mark, what: str) -> None:
        self._total += nodes
        self._reach = max(self._reach, reach)
        if reach > MAX_DEPTH:
            raise _Refused(None, None, f"{what} nests deeper than {MAX_DEPTH} levels (the nesting limit)", mark)
        if self._total > MAX_NODES:
            raise _Refused(None, None, f"{what} expands the document past {MAX_NODES:,} nodes (the alias "
                                       f"expansion limit; an alias bomb?)", mark)

    def compose_node(self, parent: Any, index: Any) -> yaml.Node:
        event = self.peek_event()
        level = self._depth + 1
        if isinstance(event, yaml.AliasEvent):
            name = event.anchor
            if name in self._open:
                raise _Refused(None, None, f"recursive alias *{name} inside the node &{name} anchors", event.start_mark)
            if name in self._anchored:  # (an undefined alias: PyYAML's own error)
                nodes, height = self._anchored[name]
                self._grow(nodes, level + height, event.start_mark, f"alias *{name}")
            return super().compose_node(parent, index)
        self._grow(1, level, event.start_mark, "this node")
        total, reach = self._total, self._reach
        self._depth, self._reach = level, level
        if event.anchor is not None:
            self._open.add(event.anchor)
        node = super().compose_node(parent, index)
        if event.anchor is not None:
            self._open.discard(event.anchor)
            self._anchored[event.anchor] = (self._total - total + 1, self._reach - level)
        self._depth, self._reach = level - 1, max(reach, self._reach)
        return node


#: how deep a YAML document may nest (aliases expanded); real pipelines nest under 10 levels
MAX_DEPTH = 100
#: how many nodes a YAML document may expand to (aliases expanded); real pipelines have a few hundred
MAX_NODES = 1_000_000


class _Refused(yaml.composer.ComposerError):
    """A document past a limit of :class:`_Loader` (not a syntax error)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def load_value(text: str) -> Any:
    """One YAML value (a ``--set``'s), read as the files are (:class:`_Loader`)."""
    return yaml.load(text, Loader=_Loader)


def _mark(file: str, m: yaml.Mark) -> Mark:
    return Mark(file, m.line + 1, m.column + 1)


def _construct(node: yaml.Node, file: str, path: KeyPath, marks: dict, problems: list,
               built: set[int] | None = None) -> Any:
    """``node`` as data, its marks under ``path`` and its problems; ``built``: the mapping nodes
    constructed so far in this file (an anchor merged again reports its problems only once)."""
    built = set() if built is None else built
    marks[path] = _mark(file, node.start_mark)
    if isinstance(node, yaml.MappingNode):
        built.add(id(node))
        out: dict[str, Any] = {}
        merged: list[yaml.MappingNode] = []  # YAML merge keys (`<<: *anchor`)
        own = []
        for knode, vnode in node.value:
            if knode.tag == "tag:yaml.org,2002:merge":
                subs = vnode.value if isinstance(vnode, yaml.SequenceNode) else [vnode]
                if not all(isinstance(v, yaml.MappingNode) for v in subs):
                    problems.append(Problem(_mark(file, knode.start_mark), "a merge key (<<) takes a mapping "
                                            "(an anchored one, *name) or a list of them"))
                else:
                    merged.extend(subs)
            else:
                own.append((knode, vnode))
        # merged keys first, in order, the first mapping's value of a key winning (YAML 1.1, as
        # PyYAML): key order matters (the first host takes the nodes without one). Their marks are
        # the anchor's own lines (relative paths then resolve from the file that wrote them); the
        # anchor's problems are reported where it is defined, not once per merge
        from_merge: set[str] = set()
        for sub in merged:
            sub_marks: dict[KeyPath, Mark] = {}
            # an inline mapping (`<<: {k: 1}`) is defined here: its problems are this mapping's
            sub_problems = [] if id(sub) in built else problems
            for key, value in _construct(sub, file, path, sub_marks, sub_problems, built).items():
                if key in out:
                    continue
                out[key] = value
                from_merge.add(key)
                for p, m in sub_marks.items():
                    if p[:len(path) + 1] == path + (key,):
                        marks[p] = m
        seen: set[str] = set()
        for knode, vnode in own:
            key = _Loader.construct_scalar(_Loader(""), knode) if isinstance(knode, yaml.ScalarNode) else None
            if key is None or not isinstance(knode, yaml.ScalarNode):
                problems.append(Problem(_mark(file, knode.start_mark), "mapping keys must be plain scalars"))
                continue
            key = str(key)
            if key in seen:
                problems.append(Problem(_mark(file, knode.start_mark), f"duplicate key {key!r}"))
                continue
            seen.add(key)
            if key in from_merge:  # a key of its own replaces a merged one, in its place (as PyYAML)
                for p in [p for p in marks if p[:len(path) + 1] == path + (key,)]:
                    del marks[p]  # the merged value's marks: not this value's
            out[key] = _construct(vnode, file, path + (key,), marks, problems, built)
            # point a mapping value's errors at its key, which is where the user looks
            if isinstance(vnode, (yaml.MappingNode, yaml.SequenceNode)):
                marks[path + (key,)] = _mark(file, knode.start_mark)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_construct(v, file, path + (str(i),), marks, problems, built) for i, v in enumerate(node.value)]
    loader = _Loader("")
    try:
        return loader.construct_object(node, deep=True)
    except yaml.YAMLError:
        raise
    except _TAG_MISFIT as e:  # a tag its value does not fit
        problems.append(Problem(_mark(file, node.start_mark),
                                f"{node.value!r} is not a valid {node.tag.rsplit(':', 1)[-1]}{_misfit_why(e)}"))
        return None


#: what a tag whose value does not fit it raises from PyYAML's constructors ('!!int abc': ValueError,
#: '!!timestamp abc': AttributeError from its internals)
_TAG_MISFIT = (ValueError, TypeError, AttributeError, OverflowError)


def _misfit_why(e: BaseException) -> str:
    """`` (the reason)`` of a tag misfit where it is the user's (int(), float()), else nothing."""
    return f" ({e})" if isinstance(e, (ValueError, OverflowError)) else ""


def _first_line(e: yaml.YAMLError) -> str:
    """What is wrong, without the rest of PyYAML's text (it spans lines: ``in "<unicode string>", line
    3, column 45:``, the line, a caret), which the file:line:col in front of it already says."""
    return getattr(e, "problem", None) or str(e).splitlines()[0]


def parse_yaml(text: str, file: str) -> tuple[Any, dict[KeyPath, Mark]]:
    """Parse YAML text into data and marks. Raises PipelineError on syntax errors."""
    try:
        root = yaml.compose(text, Loader=_Loader)
    except yaml.MarkedYAMLError as e:
        m = e.problem_mark or e.context_mark
        where = _mark(file, m) if m else Mark(file, 1, 1)
        kind = "YAML error" if isinstance(e, _Refused) else "YAML syntax error"
        raise PipelineError([Problem(where, f"{kind}: {e.problem or e.context}")]) from None
    except yaml.YAMLError as e:  # a character YAML does not allow (ReaderError: a position, no mark)
        pos = getattr(e, "position", None)
        where = (Mark(file, text.count("\n", 0, pos) + 1, pos - text.rfind("\n", 0, pos))
                 if isinstance(pos, int) and 0 <= pos <= len(text) else Mark(file, 1, 1))
        raise PipelineError([Problem(where, f"YAML error: {_first_line(e)}")]) from None
    marks: dict[KeyPath, Mark] = {}
    problems: list[Problem] = []
    if root is None:
        return {}, {(): Mark(file, 1, 1)}
    try:
        data = _construct(root, file, (), marks, problems)
    except yaml.YAMLError as e:
        m = getattr(e, "problem_mark", None)
        where = _mark(file, m) if m else Mark(file, 1, 1)
        raise PipelineError([Problem(where, f"YAML error: {_first_line(e)}")]) from None
    if problems:
        raise PipelineError(problems)
    return data, marks


def _merge(base: Any, top: Any, path: KeyPath = ()) -> Any:
    """Deep-merge ``top`` over ``base``: mappings merge, anything else is replaced.

    A key set to ``null`` in the including file removes the included key (a node, an input, a
    param — which then takes its default), as in Helm values files.
    """
    if not (isinstance(base, dict) and isinstance(top, dict)):
        return top
    out = dict(base)
    for k, v in top.items():
        if v is None and k in base:
            out.pop(k, None)
        else:
            out[k] = _merge(out[k], v, path + (k,)) if k in out else v
    return out


def _display(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _is_fifo(path: Path) -> bool:
    try:
        return stat.S_ISFIFO(path.stat().st_mode)
    except OSError:
        return False


def _kind(path: Path) -> str | None:
    """What ``path`` is when it is there but is neither a regular file, a pipe nor a folder (``/dev/null``
    was "not found"), or None when it is not there."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return None
    return ("a character device" if stat.S_ISCHR(mode) else "a block device" if stat.S_ISBLK(mode) else
            "a socket" if stat.S_ISSOCK(mode) else "not a regular file")


def load_document(path: str | Path, overrides: list[str] | None = None, _stack: tuple[Path, ...] = (),
                  overlays: list[str | Path] | None = None, _what: str = "pipeline file",
                  _included: tuple[str, Mark | None] | None = None) -> Document:
    """Load a pipeline YAML file with its includes, then ``overlays`` merged on top (``--overlay``
    files: the same format, applied in order after the file itself), then ``--set`` overrides.
    ``_included``: the ``include:`` entry that names ``path`` and its mark, where a file that cannot
    be read is reported (as one that is missing)."""
    path = Path(path)
    disp = _display(path)
    if path.is_dir():
        raise PipelineError([Problem(None, f"{_what} {disp!r} is a directory, not a YAML file")])
    if not path.is_file() and not _is_fifo(path):  # a pipe (`<(cat p.yaml)`) is read, once
        what = _kind(path)
        why = f"is {what}, not a YAML file" if what else "not found"
        raise PipelineError([Problem(None, f"{_what} {disp!r} {why}")])
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        why = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        if _included is not None:  # at the include: entry, as a missing included file is
            inc, imark = _included
            raise PipelineError([Problem(imark, f"cannot read included file {inc!r} ({disp}): {why}")]) from None
        raise PipelineError([Problem(None, f"cannot read {_what} {disp!r}: {e}")]) from None
    data, marks = parse_yaml(text, disp)
    if not isinstance(data, dict):
        raise PipelineError([Problem(marks.get(()), f"a{'n' if _what[0] in 'aeiou' else ''} {_what} must be a mapping "
                                                    f"(name:, nodes:, ...)")])
    files = [path]
    includes = data.pop("include", None) or []
    if isinstance(includes, str):
        includes = [includes]
    merged: dict[str, Any] = {}
    mmarks: dict[KeyPath, Mark] = {}
    problems: list[Problem] = []
    for i, inc in enumerate(includes if isinstance(includes, list) else []):
        imark = marks.get(("include", str(i))) or marks.get(("include",))
        if not isinstance(inc, str):
            problems.append(Problem(imark, "include entries must be file paths"))
            continue
        ipath = (path.parent / inc)
        chain = _stack + (path,)
        resolved = [p.resolve() for p in chain]
        if ipath.resolve() in resolved:
            if ipath.resolve() == path.resolve():
                problems.append(Problem(imark, f"include cycle: {inc!r} includes itself"))
            else:  # name the whole loop: a.yaml -> b.yaml -> a.yaml
                loop = chain[resolved.index(ipath.resolve()):] + (ipath,)
                problems.append(Problem(imark, f"include cycle: {' -> '.join(_display(p) for p in loop)}"))
            continue
        if ipath.is_dir():
            problems.append(Problem(imark, f"included path {inc!r} is a directory, not a YAML file "
                                           f"({_display(ipath)})"))
            continue
        if not ipath.is_file() and not _is_fifo(ipath):
            what = _kind(ipath)
            why = f"is {what}, not a YAML file" if what else "not found"
            problems.append(Problem(imark, f"included file {inc!r} {why} (looked for {_display(ipath)})"))
            continue
        try:
            sub = load_document(ipath, None, _stack + (path,), _included=(inc, imark))
        except PipelineError as e:
            problems.extend(e.problems)
            continue
        merged = _merge(merged, sub.data)
        mmarks.update(sub.marks)
        files.extend(sub.files)
    if not isinstance(includes, list):
        problems.append(Problem(marks.get(("include",)), "include must be a list of file paths"))
    if problems:
        raise PipelineError(problems)
    merged = _merge(merged, data)
    mmarks.update({k: v for k, v in marks.items() if k != ("include",)})
    mmarks[()] = marks.get((), Mark(disp, 1, 1))
    for ov in overlays or ():
        sub = load_document(ov, None, _stack + (path,), _what="overlay file")
        keys = set(sub.data) if isinstance(sub.data, dict) else set()
        from schemas.pipeline import PipelineSpec

        other = None if keys & (set(PipelineSpec.model_fields) - {"name"}) else (  # a profile and a world have a name too
            "a robot profile, not an overlay: a pipeline names it with robot: <path> (or --set robot=<path>)"
            if keys & {"camera", "drive", "sonar", "footprint"} else
            "a simulator world, not an overlay: a sim.mujoco node takes it as params.world (or --set "
            "sim.params.world=<path>)"
            if keys & {"arena", "boxes", "balls", "chessboards", "start", "lighting"} else None)
        if other is not None:  # its fields were four 'unknown field' lines, one per section
            raise PipelineError([Problem(sub.marks.get((), Mark(str(ov), 1, 1)), f"this is {other}")])
        merged = _merge(merged, sub.data)
        mmarks.update({k: v for k, v in sub.marks.items() if k != ()})
        files.extend(sub.files)
    doc = Document(merged, mmarks, path, files)
    if overrides:
        try:
            apply_overrides(doc, overrides)
        except PipelineError as e:  # reported by build_graph, with whatever else is wrong
            doc.pending.extend(e.problems)
    return doc


def _remove(doc: Document, parts: list[str]) -> str | None:
    """Remove ``nodes.<id>`` or ``nodes.<id>.inputs.<port>`` (and their marks); what is wrong, or
    None. Nothing is created on the way: removing what is not there is an error."""
    node = (doc.data.get("nodes") or {}).get(parts[1]) if len(parts) == 4 else None
    holder = doc.data.get("nodes") if len(parts) == 2 else (node.get("inputs") if isinstance(node, dict) else None)
    if not isinstance(holder, dict) or parts[-1] not in holder:
        near = nearest(parts[-1], list(holder) if isinstance(holder, dict) else [])
        what = (f"no node {parts[1]!r} to remove" if len(parts) == 2 else
                f"node {parts[1]!r} has no input {parts[-1]!r} to remove")
        return what + (f"; did you mean {near!r}?" if near else "")
    del holder[parts[-1]]
    path = tuple(parts)
    for k in [k for k in doc.marks if k[:len(path)] == path]:
        del doc.marks[k]
    return None


def apply_overrides(doc: Document, overrides: list[str]) -> None:
    """Apply ``key.path=value`` overrides in place (value parsed as YAML)."""
    from schemas.pipeline import PipelineSpec

    problems: list[Problem] = []
    top = list(PipelineSpec.model_fields)
    for i, item in enumerate(overrides):
        where = Mark("--set", i + 1, 1)
        nodes = doc.data.get("nodes") if isinstance(doc.data.get("nodes"), dict) else {}  # an earlier --set may add one
        if "=" not in item:
            problems.append(Problem(where, f"override {item!r} must look like key.path=value"))
            continue
        key, raw = item.split("=", 1)
        parts = key.strip().split(".")
        if not key.strip():
            problems.append(Problem(where, f"override {item!r} has an empty key"))
            continue
        if not all(parts):  # 'threshold..params.space' was read as 'threshold.params.space'
            problems.append(Problem(where, f"override {item!r}: key {key.strip()!r} has an empty part "
                                           f"(two dots, or a dot at an end)"))
            continue
        if parts[0] in nodes and parts[0] not in top:  # a pipeline field wins; such a node is nodes.<id>...
            parts = ["nodes"] + parts
        elif parts[0] not in top:  # neither a node nor a pipeline field: most likely a misspelt node
            near = nearest(parts[0], [*nodes, *top])
            hint = (f"; did you mean {'node ' if near in nodes else ''}{near!r}?" if near else
                    f"; its nodes: {', '.join(nodes) or 'none'}")
            problems.append(Problem(where, f"override {item!r}: {parts[0]!r} is neither a node of this pipeline "
                                           f"nor a pipeline field{hint}"))
            continue
        if parts[0] == "robot" and len(parts) > 1 and isinstance(doc.data.get("robot"), str):
            doc.data["robot"] = {"profile": doc.data["robot"]}  # a profile path gains overrides
        try:
            value = load_value(raw) if raw.strip() else ""
        except yaml.YAMLError as e:  # str(e) spans lines (a snippet, a caret, '<unicode string>')
            m = getattr(e, "problem_mark", None)
            at = f" at column {m.column + 1} of the value" if m is not None else ""
            problems.append(Problem(where, f"override {item!r}: value is not valid YAML ({_first_line(e)}{at})"))
            continue
        except _TAG_MISFIT as e:  # '!!int abc', '!!timestamp abc'
            problems.append(Problem(where, f"override {item!r}: the value does not fit its tag{_misfit_why(e)}"))
            continue
        if value is None and parts[0] == "nodes" and (len(parts) == 2 or (len(parts) == 4 and parts[2] == "inputs")):
            why = _remove(doc, parts)  # as `sim: null` in an overlay: the node (or the wire) goes
            if why:
                problems.append(Problem(where, f"override {item!r}: {why}"))
            else:
                doc.removed[tuple(parts)] = Mark("--set", i + 1, len(key) - len(key.lstrip()) + 1)
            continue
        cur: Any = doc.data
        blocked = None
        for j, p in enumerate(parts[:-1]):
            if not isinstance(cur.get(p), dict):
                if p in cur and cur[p] is not None:
                    blocked = ".".join(parts[:j + 1])  # a scalar or list on the way: no write one level up
                    break
                cur[p] = {}
                doc.marks[tuple(parts[:j + 1])] = where  # a key this override made: its errors are the --set's
            cur = cur[p]
        if blocked is not None:
            problems.append(Problem(where, f"override {item!r}: {blocked} is not a mapping"))
            continue
        path = tuple(parts)
        cur[parts[-1]] = value
        for k in [k for k in doc.marks if len(k) > len(path) and k[:len(path)] == path]:
            del doc.marks[k]  # the replaced value's items: their errors are now this --set's
        doc.marks[path] = Mark("--set", i + 1, len(key) + 2)
    if problems:
        raise PipelineError(problems)
