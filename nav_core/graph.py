"""Build a typed, validated graph from a pipeline document — before anything runs.

``load_graph(path, overrides)`` returns a :class:`Graph` or raises :class:`PipelineError` with
every problem at once, each as ``file:line:col: node 'id' field: message``:
unknown plugin, unknown port, output type not accepted by the input, required input unconnected,
a cycle without a ``latest`` edge to break it, params that fail their model, an undeclared host,
a malformed or missing robot profile, a file a node's params name that is missing or malformed
(:meth:`nav_core.plugin.Plugin.check_params`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from nav_core.errors import PipelineError, Problem, exception_text, nearest, validation_message
from nav_core.loader import Document, _display, _merge, load_document, parse_yaml
from nav_core.plugin import Context, Input, Plugin, PluginParams
from nav_core.registry import Registry, default_registry
from schemas.pipeline import PipelineSpec


@dataclass(frozen=True)
class Edge:
    src: str
    src_port: str
    dst: str
    dst_port: str
    type_name: str
    policy: str

    def __str__(self) -> str:
        return f"{self.src}/{self.src_port} -> {self.dst}/{self.dst_port}"


@dataclass
class Node:
    id: str
    plugin: str
    cls: type[Plugin]
    params: PluginParams
    host: str | None
    inputs: dict[str, tuple[str, str]]  # port -> (src node, src port)
    #: top-level param -> folder of the file that set it (an included file): its relative paths
    param_dirs: dict[str, Path] = field(default_factory=dict)

    @property
    def is_source(self) -> bool:
        return bool(self.cls.source)

    def value_dirs(self) -> dict[str, Path]:
        """Param value -> folder of the file that set it, as plugins look it up
        (:attr:`nav_core.plugin.Context.param_dirs`: they pass the value to ``ctx.resolve``)."""
        dirs = {}
        for name, d in self.param_dirs.items():
            v = getattr(self.params, name, None)
            if isinstance(v, (str, Path)):
                dirs[str(v)] = d
        return dirs


@dataclass
class Graph:
    spec: PipelineSpec
    nodes: dict[str, Node]
    edges: list[Edge]
    order: list[str]  # topological order (latest edges ignored where they close a cycle)
    robot: dict[str, Any] = field(default_factory=dict)
    base_dir: Path = field(default_factory=Path.cwd)
    document: Document | None = None
    #: host -> folder its ``zenoh_config`` path is relative to (the file that set it)
    host_dirs: dict[str, Path] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.spec.name



def _loc_field(loc: tuple) -> str:
    return ".".join(str(x) for x in loc)


def _given_len(value: Any) -> int:
    """How many items a too-short value held before validation dropped the bad ones (-1: unknown)."""
    try:
        return len(value)
    except TypeError:
        return -1


def pydantic_problems(err: ValidationError, doc: Document, prefix: tuple[str, ...], node: str | None,
                       field_prefix: str = "", model: type[BaseModel] | None = None) -> list[Problem]:
    out = []
    errors = err.errors()
    locs = [tuple(str(x) for x in e["loc"]) for e in errors]
    for e in errors:
        loc = tuple(str(x) for x in e["loc"])
        if (e["type"] == "too_short" and any(len(o) > len(loc) and o[:len(loc)] == loc for o in locs)
                and _given_len(e.get("input")) >= e.get("ctx", {}).get("min_length", 0)):
            continue  # "at least 1 item after validation, not 0": enough were given, its items' errors say why
        fld = field_prefix + _loc_field(loc) if (field_prefix or loc) else None
        msg = validation_message(e, model)
        if e["type"] == "missing" and not prefix and len(loc) == 3 and loc[0] == "nodes" and loc[2] == "plugin":
            # an overlay's misspelt node id is a new node without a plugin: name the one meant
            nodes = doc.data.get("nodes") if isinstance(doc.data.get("nodes"), dict) else {}
            near = nearest(loc[1], [n for n, v in nodes.items() if isinstance(v, dict) and "plugin" in v])
            msg = f"field required (a new node needs a plugin{f'; did you mean node {near!r}?' if near else ''})"
        raw = _raw_value(doc.data, (*prefix, *loc))
        if isinstance(raw, str) and isinstance(e.get("input"), float) and msg.endswith(f"(got {e['input']!r})"):
            # a value given with a unit ("190 deg"): the text as written beside what it converted to
            msg = msg[: -len(f"(got {e['input']!r})")] + f"(got {raw!r} = {e['input']:.6g})"
        who = node
        if node is None and not prefix and not field_prefix and len(loc) >= 3 and loc[0] == "nodes":
            who, fld = loc[1], _loc_field(loc[2:])  # a node's own field: "node 'sim' params", not "nodes.sim.params"
        out.append(Problem(doc.mark(*prefix, *loc), msg, who, fld))
    return out


def _raw_value(data: Any, path: tuple[str, ...]) -> Any:
    """The value at ``path`` in the YAML data as written (None where the path does not lead)."""
    for key in path:
        if isinstance(data, dict):
            data = data.get(key)
        elif isinstance(data, (list, tuple)) and key.isdigit() and int(key) < len(data):
            data = data[int(key)]
        else:
            return None
    return data


def _resolve_robot(spec_robot: Any, doc: Document, base: Path, problems: list[Problem]) -> dict[str, Any]:
    """The robot profile as a validated plain dict (empty when the pipeline names none)."""
    if spec_robot is None:
        return {}
    data: dict[str, Any]
    if isinstance(spec_robot, str):
        spec_robot = {"profile": spec_robot}
    overrides = dict(spec_robot)
    prof = overrides.pop("profile", None)
    data = {}
    where = doc
    if prof is not None:
        pmark = doc.mark("robot", "profile") or doc.mark("robot")
        if not isinstance(prof, str):
            problems.append(Problem(pmark, f"must be a file path, got {prof!r}", None, "robot.profile"))
            return {}
        ppath = (doc.dir_of("robot", "profile") or doc.dir_of("robot") or base) / prof
        if not ppath.is_file():
            problems.append(Problem(pmark, f"robot profile {prof!r} not found (looked for {ppath})", None, "robot"))
            return {}
        pdisp = _display(ppath)
        try:
            text = ppath.read_text()
        except (OSError, UnicodeDecodeError) as e:
            problems.append(Problem(pmark, f"cannot read robot profile {pdisp!r}: {e}", None, "robot"))
            return {}
        try:
            data, pmarks = parse_yaml(text, pdisp)
        except PipelineError as e:
            problems.extend(e.problems)
            return {}
        if not isinstance(data, dict):
            problems.append(Problem(pmarks.get(()), "a robot profile must be a mapping (name:, drive:, camera:, ...)",
                                    None, "robot"))
            return {}
        # a profile value's error points into the profile; a value the pipeline (or --set) overrides, at that
        marks = {("robot",) + k: m for k, m in pmarks.items()}
        marks.update({k: m for k, m in doc.marks.items() if k[:1] == ("robot",) and len(k) > 1 and k[1] != "profile"})
        where = Document(doc.data, marks, doc.path)
    data = _merge(data or {}, overrides)
    try:
        from schemas.robot import RobotProfile
    except ImportError:
        return data
    try:
        return RobotProfile.model_validate(data).model_dump()
    except ValidationError as e:
        problems.extend(pydantic_problems(e, where, ("robot",), None, "robot.", RobotProfile))
        return {}


def _check_hosts(spec: PipelineSpec, doc: Document, base: Path, problems: list[Problem]) -> None:
    """Each host's endpoints and its ``zenoh_config`` file, checked as ``navflow run --host`` would
    (no zenoh import): so ``navflow check`` finds a missing or wrong config file, not the run."""
    from nav_core.transport.zenoh_config import (ZenohConfigError, _endpoints, config_path, host_entry,
                                                 read_zenoh_config)

    for name, hs in spec.hosts.items():
        entry = host_entry(hs)
        for key in ("listen", "connect"):
            try:
                _endpoints(entry, key, name)
            except ZenohConfigError as e:
                problems.append(Problem(doc.mark("hosts", name, key) or doc.mark("hosts", name), str(e)))
        cfg = entry.get("zenoh_config")
        if cfg is None:
            continue
        m = doc.mark("hosts", name, "zenoh_config") or doc.mark("hosts", name)
        path = config_path(cfg, doc.dir_of("hosts", name, "zenoh_config") or base)
        if path.is_dir():
            problems.append(Problem(m, f"zenoh config path {cfg!r} is a directory, not a JSON5 file ({path})",
                                    None, f"hosts.{name}.zenoh_config"))
            continue
        if not path.is_file():
            problems.append(Problem(m, f"zenoh config file {cfg!r} not found (looked for {path})", None,
                                    f"hosts.{name}.zenoh_config"))
            continue
        try:
            read_zenoh_config(path)
        except ZenohConfigError as e:  # each line is already 'config-file:line: ...'
            problems.extend(Problem(None, f"{line} (hosts.{name}.zenoh_config)") for line in str(e).splitlines())


def executor_of(spec: PipelineSpec, executor: str | None = None, host: str | None = None) -> str:
    """The executor a run uses: ``executor`` if given, zenoh with a ``host``, else the pipeline's,
    except that a zenoh pipeline run without a host runs every host's nodes in this one process,
    threaded as over zenoh: ``realtime`` (``navflow run split.yaml`` works on one machine)."""
    if executor:
        return executor
    if host:
        return "zenoh"
    return "realtime" if spec.executor == "zenoh" else spec.executor


def placed_on(spec: PipelineSpec, node_host: str | None) -> str | None:
    """Where a node runs: its ``host``, else the first declared host (None if none are declared)."""
    return node_host if node_host is not None or not spec.hosts else next(iter(spec.hosts))


def build_graph(doc: Document, registry: Registry | None = None, host: str | None = None,
                executor: str | None = None) -> Graph:
    """Validate a loaded document and wire it into a Graph (raises PipelineError, with the problems
    loading left pending first: malformed ``--set`` items).

    ``host``: the process runs only that host's nodes (``navflow run --host``), so only their
    :meth:`~nav_core.plugin.Plugin.check_params` run (another machine's files need not exist here).
    ``executor``: the one the run will use when it is not the pipeline's own (``navflow run
    --executor``); under lockstep, ``check_params`` sees the clock's tick (``Context.tick_s``).
    """
    try:
        graph = _build_graph(doc, registry, host, executor)
    except PipelineError as e:
        if doc.pending:
            raise PipelineError([*doc.pending, *e.problems]) from None
        raise
    if doc.pending:
        raise PipelineError(list(doc.pending))
    return graph


def _other_kind(data: Any) -> str | None:
    """What a file that is not a pipeline is, for the one line that says so (None: a pipeline, or
    something that is nothing else either, whose own field errors then say what is wrong)."""
    if not isinstance(data, dict) or "nodes" in data and "name" in data:
        return None
    keys = set(data)
    if "nodes" not in keys and keys & {"camera", "drive", "sonar", "footprint"}:
        return "this is a robot profile, not a pipeline: a pipeline names it with robot: <path>"
    if "nodes" not in keys and keys & {"arena", "boxes", "balls", "chessboards", "start", "lighting"}:
        return "this is a simulator world, not a pipeline: a sim.mujoco node takes it as params.world"
    nodes = data.get("nodes")
    if "name" not in keys and "include" not in keys and isinstance(nodes, dict) and None in nodes.values():
        return ("this is an overlay (no name:, nodes removed with null), not a pipeline: give it to a pipeline with "
                "--overlay, e.g. navflow check PIPELINE --overlay FILE")
    if ("name" not in keys and "include" not in keys and isinstance(nodes, dict) and nodes
            and all(isinstance(v, dict) and "plugin" not in v for v in nodes.values())):
        # (pipelines/params/*.yaml): no node of its own; a pipeline needs a name and a plugin per node
        return ("this is a part of a pipeline (no name:, and its nodes only set the params or inputs of nodes "
                "another file defines), not a pipeline: a pipeline includes it (include: [FILE]) or takes it "
                "with --overlay, e.g. navflow check PIPELINE --overlay FILE")
    return None


def _build_graph(doc: Document, registry: Registry | None, host: str | None, executor: str | None) -> Graph:
    registry = registry or default_registry()
    problems: list[Problem] = []
    defaulted = False  # a wrong top-level value replaced by its default: node checks would judge that
    top = doc.data
    if isinstance(top, dict) and any(isinstance(k, str) and k.startswith("x-") for k in top):
        top = {k: v for k, v in top.items() if not (isinstance(k, str) and k.startswith("x-"))}  # anchors' holders
    kind = _other_kind(top)
    if kind:  # a robot profile, a world or an overlay checked (or run) as a pipeline
        raise PipelineError([Problem(doc.mark(), kind)])
    if isinstance(top, dict) and isinstance(top.get("nodes"), dict) and None in top["nodes"].values():
        # `node: null` removes a node of an included file; one left over removed nothing (a typo, or
        # a file checked on its own that is an overlay): pydantic said "should be a valid dictionary"
        real = [k for k, v in top["nodes"].items() if v is not None]
        for k in [k for k, v in top["nodes"].items() if v is None]:
            near = nearest(str(k), real)
            problems.append(Problem(doc.mark("nodes", k), f"null removes a node of an included file, but there is no "
                                    f"node {k!r} to remove{f'; did you mean {near!r}?' if near else ''}", None, f"nodes.{k}"))
        top = {**top, "nodes": {k: v for k, v in top["nodes"].items() if v is not None}}
    try:
        spec = PipelineSpec.model_validate(top)
    except ValidationError as e:
        problems.extend(pydantic_problems(e, doc, (), None, model=PipelineSpec))
        # a wrong top-level value (name, executor, clock, ...) need not hide the nodes' problems: go
        # on with those keys at their defaults; a malformed node or nodes map stops here
        bad = {err["loc"][0] for err in e.errors() if err["loc"]}
        if not bad or bad & {"nodes", "hosts"} or not isinstance(top, dict):
            raise PipelineError(problems) from None
        data = {k: v for k, v in top.items() if k not in bad}
        if "name" in bad:
            data["name"] = "pipeline"
        try:
            spec = PipelineSpec.model_validate(data)
        except ValidationError:
            raise PipelineError(problems) from None
        defaulted = True
    base = doc.path.parent if doc.path else Path.cwd()
    before = len(problems)
    robot = _resolve_robot(spec.robot, doc, base, problems)
    # an invalid profile resolves to {}, a wrong clock to the default one: the nodes' own checks
    # would then report what those lack (no drive limits, a sim dt off the clock) on top of the real
    # error; only the file checks every plugin has (path params) still run
    robot_ok = len(problems) == before and not defaulted
    _check_hosts(spec, doc, base, problems)

    if not spec.nodes:
        problems.append(Problem(doc.mark("nodes") or doc.mark(), "a pipeline needs at least one node (nodes: is empty)",
                                None, "nodes"))
    # a declared host without nodes is a typo (a misspelt name in --set hosts.<name>... made a new,
    # empty host and left the real one's endpoints as they were) or a leftover: nothing would run there
    used = {placed_on(spec, ns.host) for ns in spec.nodes.values()}
    for name in spec.hosts if used <= set(spec.hosts) else ():  # (a node's undeclared host is the error then)
        if name not in used:
            near = nearest(name, [h for h in spec.hosts if h != name])
            problems.append(Problem(doc.mark("hosts", name) or doc.mark("hosts"),
                                    f"host {name!r} has no nodes: a node names its host with host:, and nodes "
                                    f"without one run on the first host ({next(iter(spec.hosts))!r})"
                                    f"{f'; a typo of {near!r}?' if near else ''}", None, "hosts"))
    nodes: dict[str, Node] = {}
    for nid, ns in spec.nodes.items():
        m = doc.mark("nodes", nid)
        if not nid or nid.startswith("@") or any(c in nid for c in "/*$?#"):
            problems.append(Problem(m, "node ids become zenoh key chunks: non-empty, no '/', '*', '$', '?' or '#', "
                                       "and not starting with '@'", nid))
        if ns.host is not None and ns.host not in spec.hosts:
            declared = ", ".join(sorted(spec.hosts)) or "none declared"
            near = nearest(ns.host, spec.hosts)
            problems.append(Problem(doc.mark("nodes", nid, "host"),
                                    f"host {ns.host!r} is not declared under hosts: ({declared})"
                                    f"{f'; did you mean {near!r}?' if near else ''}", nid, "host"))
        if ns.plugin not in registry:
            near = nearest(ns.plugin, registry.names())
            hint = f"; did you mean {near!r}?" if near else "; see `navflow plugins`"
            problems.append(Problem(doc.mark("nodes", nid, "plugin"), f"unknown plugin {ns.plugin!r}{hint}",
                                    nid, "plugin"))
            continue
        rec = registry.record(ns.plugin)
        if not rec.ok:
            problems.append(Problem(doc.mark("nodes", nid, "plugin"), f"plugin {ns.plugin!r} is unusable: {rec.error}",
                                    nid, "plugin"))
            continue
        cls = rec.cls
        try:
            params = cls.Params.model_validate(ns.params)
        except ValidationError as e:
            problems.extend(pydantic_problems(e, doc, ("nodes", nid, "params"), nid, "params.", cls.Params))
            params = None
        pdirs = {k: d for k, v in ns.params.items() if isinstance(v, str)
                 and (d := doc.dir_of("nodes", nid, "params", k)) is not None}
        nodes[nid] = Node(nid, ns.plugin, cls, params, ns.host, {}, pdirs)  # type: ignore[arg-type]
        if params is not None and (host is None or placed_on(spec, ns.host) == host):
            _check_params(nodes[nid], spec, robot, base, doc, problems, executor_of(spec, executor, host),
                          files_only=not robot_ok)

    edges: list[Edge] = []
    for nid, node in nodes.items():
        ns = spec.nodes[nid]
        for port, ref in ns.inputs.items():
            m = doc.mark("nodes", nid, "inputs", port)
            if port not in node.cls.inputs:
                known = ", ".join(node.cls.inputs) or "none"
                problems.append(Problem(m, f"unknown input port {port!r} of plugin {node.plugin!r} (inputs: {known})",
                                        nid, f"inputs.{port}"))
                continue
            if not isinstance(ref, str) or ref.count("/") != 1:
                problems.append(Problem(m, f"expected 'node/port', got {ref!r}", nid, f"inputs.{port}"))
                continue
            src, sport = ref.split("/")
            if src not in spec.nodes:
                near = nearest(src, spec.nodes)
                hint = f"; did you mean {near!r}?" if near else ""
                problems.append(Problem(m, f"no node {src!r} in this pipeline{hint}", nid, f"inputs.{port}"))
                continue
            if src not in nodes:
                continue  # its own problem is already reported
            outs = nodes[src].cls.outputs
            if sport not in outs:
                known = ", ".join(outs) or "none"
                problems.append(Problem(m, f"node {src!r} has no output {sport!r} (outputs: {known})",
                                        nid, f"inputs.{port}"))
                continue
            inp: Input = node.cls.inputs[port]
            otype = outs[sport].type
            if not issubclass(otype, inp.type):
                problems.append(Problem(m, f"type mismatch: {src}/{sport} emits {otype.__name__}, input {port!r} "
                                           f"accepts {inp.type.__name__}", nid, f"inputs.{port}"))
                continue
            got = _encoding_of(nodes[src], sport) if inp.encodings else None
            if got is not None and got not in inp.encodings:
                problems.append(Problem(m, f"encoding mismatch: {src}/{sport} gives {got} images with its params, "
                                           f"input {port!r} of {node.plugin!r} takes {' or '.join(inp.encodings)}",
                                        nid, f"inputs.{port}"))
                continue
            node.inputs[port] = (src, sport)
            edges.append(Edge(src, sport, nid, port, otype.__name__, inp.policy))
        for port, inp in node.cls.inputs.items():
            if inp.required and port not in ns.inputs:
                gone = doc.removed.get(("nodes", nid, "inputs", port))  # a --set ...=null removed the wire
                problems.append(Problem(gone or doc.mark("nodes", nid), f"required input {port!r} "
                                        f"({inp.type.__name__}) is not connected"
                                        f"{' (removed by this --set)' if gone else ''}", nid, f"inputs.{port}"))

    order, cycle = _toposort(list(nodes), edges)
    if cycle:
        path = " -> ".join(cycle + [cycle[0]])
        # at the input that closes it: the first-declared node's fifo input from the cycle's last node
        port = next((e.dst_port for e in edges if e.dst == cycle[0] and e.src == cycle[-1] and e.policy != "latest"),
                    None)
        mark = doc.mark("nodes", cycle[0], "inputs", port) if port else doc.mark("nodes", cycle[0])
        problems.append(Problem(mark, f"cycle without a 'latest' input to break it: {path}", cycle[0],
                                f"inputs.{port}" if port else None))
    if problems:
        raise PipelineError(problems)
    host_dirs = {h: d for h in spec.hosts if (d := doc.dir_of("hosts", h, "zenoh_config")) is not None}
    return Graph(spec, nodes, edges, order, robot, base, doc, host_dirs)


def _encoding_of(node: Node, port: str) -> str | None:
    """The image encoding ``node``'s output ``port`` gives with its params, if its plugin says (and
    its params validated); a plugin's own code raising is taken as not saying."""
    if node.params is None:
        return None
    try:
        return node.cls.output_encoding(port, node.params)
    except Exception:  # noqa: BLE001 - third-party code: no claim, no check
        return None


def _check_params(node: Node, spec: PipelineSpec, robot: dict, base: Path, doc: Document,
                  problems: list[Problem], executor: str = "lockstep", files_only: bool = False) -> None:
    """The plugin's own pre-run checks (:meth:`Plugin.check_params`: files its params name);
    ``files_only``: just the base class's checks of the path params (the profile or the clock is
    wrong, and a plugin's own checks would judge a stand-in)."""
    wired = frozenset(port for port, ref in spec.nodes[node.id].inputs.items() if ref)
    # the outputs something reads (on any host): a check may skip what only an unread output needs
    read = frozenset(ref.split("/", 1)[1] for ns in spec.nodes.values() for ref in ns.inputs.values()
                     if isinstance(ref, str) and "/" in ref and ref.split("/", 1)[0] == node.id)
    ctx = Context(pipeline=spec.name, node_id=node.id, robot=robot, base_dir=base, param_dirs=node.value_dirs(),
                  connected_inputs=wired, consumed_outputs=read, executor=executor,
                  tick_s=1.0 / spec.clock.rate_hz if executor == "lockstep" else None)
    try:
        found = Plugin.check_params.__func__(node.cls, node.params, ctx) if files_only else \
            node.cls.check_params(node.params, ctx)
    except Exception as e:  # a plugin's check is third-party code: its bug is a problem, not a crash
        found = [("", f"plugin {node.plugin!r} check_params failed: {exception_text(e)}")]
    for name, msg in found:
        if isinstance(msg, Problem):  # a problem in a file the param names (a world): at its own line there
            where = msg.mark or (doc.mark("nodes", node.id, "params", name) if name else None) or doc.mark("nodes", node.id)
            text = f"{msg.field}: {msg.message}" if msg.field else msg.message
            problems.append(Problem(where, text, node.id, f"params.{name}" if name else None))
            continue
        if name.startswith("robot."):  # a value of the robot profile: where the pipeline (or --set) gives it
            problems.append(Problem(doc.mark(*name.split(".")), msg, node.id, name))
            continue
        m = doc.mark("nodes", node.id, "params", name) if name else None
        problems.append(Problem(m or doc.mark("nodes", node.id), msg, node.id, f"params.{name}" if name else None))


def _toposort(ids: list[str], edges: list[Edge]) -> tuple[list[str], list[str] | None]:
    """Order nodes so producers come first; ``latest`` edges do not constrain the order.

    Returns (order, None) or (partial order, a cycle of fifo edges).
    """
    succ: dict[str, list[str]] = {i: [] for i in ids}
    indeg = {i: 0 for i in ids}
    for e in edges:
        if e.policy == "latest":
            continue
        succ[e.src].append(e.dst)
        indeg[e.dst] += 1
    ready = [i for i in ids if indeg[i] == 0]
    order: list[str] = []
    while ready:
        n = ready.pop(0)
        order.append(n)
        for s in succ[n]:
            indeg[s] -= 1
            if indeg[s] == 0:
                ready.append(s)
    if len(order) == len(ids):
        return order, None
    # find one cycle among the remaining nodes for the message: every node left has a fifo
    # predecessor that is also left, so walking predecessors must come back to a node seen
    rest = set(ids) - set(order)
    pred: dict[str, list[str]] = {i: [] for i in ids}
    for e in edges:
        if e.policy != "latest":
            pred[e.dst].append(e.src)
    cur = next(i for i in ids if i in rest)
    seen: list[str] = []
    while cur not in seen:
        seen.append(cur)
        cur = next(p for p in pred[cur] if p in rest)
    cycle = seen[seen.index(cur):][::-1]  # in edge direction
    first = min(range(len(cycle)), key=lambda k: ids.index(cycle[k]))  # start at the first-declared node
    return order, cycle[first:] + cycle[:first]


def load_graph(path: str | Path, overrides: list[str] | None = None, registry: Registry | None = None,
               overlays: list[str | Path] | None = None, host: str | None = None, executor: str | None = None) -> Graph:
    """Load, merge (includes, then overlays), override and validate a pipeline file (``host``: see
    :func:`build_graph`)."""
    return build_graph(load_document(path, overrides, overlays=overlays), registry, host, executor)
