"""The zenoh configuration navflow opens its sessions with, and a checker for users' zenoh config files.

navflow sets (see ``docs/zenoh.md``):

==================================  ==========================================================
key                                 value
==================================  ==========================================================
``mode``                            ``"peer"`` (unless the user's file sets a mode)
``listen/endpoints``                the host's ``listen`` list from the pipeline's ``hosts:`` map
``connect/endpoints``               the host's ``connect`` list
``scouting/multicast/enabled``      ``false`` unless the host sets ``multicast_scouting: true``
                                    or the user's file enables it
==================================  ==========================================================

``transport/unicast/lowlatency`` is never set: with it zenoh 1.10 silently drops payloads of
about 50 KB and more (measured, ``shared/notes/measured-facts.md``), so a user file that enables
it is rejected. Every value goes through ``Config.insert_json5(key, json.dumps(value))``, because
``insert_json5`` takes JSON5 *text*.

A user's zenoh config file (JSON5) is checked before a session opens: every key of the sections in
:data:`KNOWN_KEYS` must exist in zenoh 1.x's configuration. zenoh 1.10 does reject unknown keys
itself, but its message names neither the file, the line nor the section (``unknown field `foo```);
this checker reports ``file:line: unknown zenoh config key 'scouting/multicast/foo'`` with the keys
allowed there and the closest match, all problems at once. :data:`KNOWN_KEYS` transcribes the tree
of ``str(zenoh.Config())`` of eclipse-zenoh 1.10 (which ``DEFAULT_CONFIG.json5`` documents); a test
keeps the two equal.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from pathlib import Path
from typing import Any, Mapping

from nav_core.transport import zenoh_error_text

# A leaf (None) is a value whose inside is not checked (lists, per-mode maps, free-form plugin
# configs). A dict lists the allowed keys of a section.
_V = None
KNOWN_KEYS: dict[str, Any] = {
    "id": _V,
    "metadata": _V,
    "mode": _V,
    "region_name": _V,
    "gateway": {"south": _V},
    "connect": {"endpoints": _V, "exit_on_failure": _V, "retry": _V, "timeout_ms": _V},
    "listen": {"endpoints": _V, "exit_on_failure": _V, "retry": _V, "timeout_ms": _V},
    "open": {"return_conditions": {"connect_scouted": _V, "declares": _V}},
    "scouting": {
        "timeout": _V,
        "delay": _V,
        "multicast": {
            "enabled": _V,
            "address": _V,
            "interface": _V,
            "ttl": _V,
            "autoconnect": _V,
            "autoconnect_strategy": _V,
            "listen": _V,
        },
        "gossip": {
            "enabled": _V,
            "multihop": _V,
            "target": _V,
            "autoconnect": _V,
            "autoconnect_strategy": _V,
        },
    },
    "timestamping": {"enabled": _V, "drop_future_timestamp": _V},
    "queries_default_timeout": _V,
    "routing": {"interests": {"timeout": _V}, "router": {"linkstate": {"transport_weights": _V}}},
    "aggregation": {"subscribers": _V, "publishers": _V},
    "qos": {"publication": _V, "network": _V},
    "transport": {
        "unicast": {
            "open_timeout": _V,
            "accept_timeout": _V,
            "accept_pending": _V,
            "max_sessions": _V,
            "max_links": _V,
            "lowlatency": _V,
            "qos": {"enabled": _V},
            "compression": {"enabled": _V},
        },
        "multicast": {
            "join_interval": _V,
            "max_sessions": _V,
            "qos": {"enabled": _V},
            "compression": {"enabled": _V},
        },
        "link": {
            "protocols": _V,
            "tx": {
                "sequence_number_resolution": _V,
                "lease": _V,
                "keep_alive": _V,
                "batch_size": _V,
                "threads": _V,
                "queue": {
                    "size": {
                        "control": _V,
                        "real_time": _V,
                        "interactive_high": _V,
                        "interactive_low": _V,
                        "data_high": _V,
                        "data": _V,
                        "data_low": _V,
                        "background": _V,
                    },
                    "congestion_control": {
                        "drop": {"wait_before_drop": _V, "max_wait_before_drop_fragments": _V},
                        "block": {"wait_before_close": _V},
                    },
                    "batching": {"enabled": _V, "time_limit": _V},
                    "allocation": {"mode": _V},
                },
            },
            "rx": {"buffer_size": _V, "max_message_size": _V},
            "tls": {
                "root_ca_certificate": _V,
                "listen_private_key": _V,
                "listen_certificate": _V,
                "enable_mtls": _V,
                "connect_private_key": _V,
                "connect_certificate": _V,
                "verify_name_on_connect": _V,
                "close_link_on_expiration": _V,
                "so_sndbuf": _V,
                "so_rcvbuf": _V,
            },
            "tcp": {"so_sndbuf": _V, "so_rcvbuf": _V},
            "unixpipe": {"file_access_mask": _V},
        },
        "shared_memory": {
            "enabled": _V,
            "mode": _V,
            "transport_optimization": {
                "enabled": _V,
                "pool_size": _V,
                "message_size_threshold": _V,
                "messages": _V,
            },
        },
        "auth": {
            "usrpwd": {"user": _V, "password": _V, "dictionary_file": _V},
            "pubkey": {
                "public_key_pem": _V,
                "private_key_pem": _V,
                "public_key_file": _V,
                "private_key_file": _V,
                "key_size": _V,
                "known_keys_file": _V,
            },
        },
    },
    "adminspace": {"enabled": _V, "permissions": {"read": _V, "write": _V}},
    "namespace": _V,
    "downsampling": _V,
    "access_control": {"enabled": _V, "default_permission": _V, "rules": _V, "subjects": _V, "policies": _V},
    "low_pass_filter": _V,
    "stats": {"filters": _V},
    "plugins_loading": {"enabled": _V, "search_dirs": _V},
    "plugins": _V,
}

_ENDPOINT = re.compile(r"^[a-z][a-z0-9-]*/\S+$")


class ZenohConfigError(ValueError):
    """A zenoh config file or a ``hosts:`` entry navflow cannot use (one problem per line)."""


# --- a small JSON5 reader that remembers the line of every key ---------------------------------
class _Json5:
    """Recursive-descent JSON5 parser (comments, unquoted keys, single quotes, trailing commas,
    hex, Infinity/NaN). ``lines[path] = line`` for every object key."""

    _IDENT = re.compile(r"[A-Za-z_$][A-Za-z0-9_$]*")
    _NUMBER = re.compile(
        r"[+-]?(?:0[xX][0-9a-fA-F]+|Infinity|NaN|(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    )
    _ESC = {"b": "\b", "f": "\f", "n": "\n", "r": "\r", "t": "\t", "v": "\v", "0": "\0"}

    def __init__(self, text: str, source: str):
        self.s = text
        self.i = 0
        self.source = source
        self.lines: dict[str, int] = {}

    def line(self, i: int | None = None) -> int:
        return self.s.count("\n", 0, self.i if i is None else i) + 1

    def error(self, what: str) -> ZenohConfigError:
        return ZenohConfigError(f"{self.source}:{self.line()}: invalid JSON5: {what}")

    def ws(self) -> None:
        s, n = self.s, len(self.s)
        while self.i < n:
            c = s[self.i]
            if c in " \t\r\n\ufeff\u00a0\u2028\u2029":
                self.i += 1
            elif s.startswith("//", self.i):
                j = s.find("\n", self.i)
                self.i = n if j < 0 else j + 1
            elif s.startswith("/*", self.i):
                j = s.find("*/", self.i + 2)
                if j < 0:
                    raise self.error("unterminated /* comment")
                self.i = j + 2
            else:
                return

    def parse(self) -> Any:
        self.ws()
        value = self.value("")
        self.ws()
        if self.i != len(self.s):
            raise self.error(f"unexpected {self.s[self.i]!r} after the top-level value")
        return value

    def value(self, path: str) -> Any:
        self.ws()
        if self.i >= len(self.s):
            raise self.error("unexpected end of file")
        c = self.s[self.i]
        if c == "{":
            return self.obj(path)
        if c == "[":
            return self.arr(path)
        if c in "\"'":
            return self.string()
        for word, val in (("true", True), ("false", False), ("null", None)):
            if self.s.startswith(word, self.i):
                self.i += len(word)
                return val
        m = self._NUMBER.match(self.s, self.i)
        if not m:
            raise self.error(f"unexpected {c!r}")
        self.i = m.end()
        t = m.group(0)
        sign = -1 if t[0] == "-" else 1
        body = t.lstrip("+-")
        if body == "Infinity":
            return sign * math.inf
        if body == "NaN":
            return math.nan
        if body[:2].lower() == "0x":
            return sign * int(body, 16)
        return float(t) if any(ch in body for ch in ".eE") else int(t)

    def string(self) -> str:
        q = self.s[self.i]
        self.i += 1
        out = []
        while True:
            if self.i >= len(self.s):
                raise self.error("unterminated string")
            c = self.s[self.i]
            self.i += 1
            if c == q:
                return "".join(out)
            if c == "\\":
                e = self.s[self.i : self.i + 1]
                self.i += 1
                if e == "u":
                    hexd = self.s[self.i : self.i + 4]
                    if not re.fullmatch(r"[0-9a-fA-F]{4}", hexd):
                        raise self.error(f"\\u must be followed by 4 hex digits, got {hexd!r}")
                    out.append(chr(int(hexd, 16)))
                    self.i += 4
                elif e == "\n":
                    continue
                else:
                    out.append(self._ESC.get(e, e))
            elif c == "\n":
                raise self.error("newline inside a string")
            else:
                out.append(c)

    def obj(self, path: str) -> dict[str, Any]:
        self.i += 1
        out: dict[str, Any] = {}
        while True:
            self.ws()
            if self.s[self.i : self.i + 1] == "}":
                self.i += 1
                return out
            at = self.i
            if self.s[self.i : self.i + 1] in ("'", '"'):
                key = self.string()
            else:
                m = self._IDENT.match(self.s, self.i)
                if not m:
                    raise self.error("expected a key or '}'")
                key = m.group(0)
                self.i = m.end()
            self.ws()
            if self.s[self.i : self.i + 1] != ":":
                raise self.error(f"expected ':' after key {key!r}")
            self.i += 1
            sub = f"{path}/{key}" if path else key
            self.lines[sub] = self.line(at)
            out[key] = self.value(sub)
            self.ws()
            c = self.s[self.i : self.i + 1]
            if c == ",":
                self.i += 1
            elif c != "}":
                raise self.error(f"expected ',' or '}}' after the value of {key!r}")

    def arr(self, path: str) -> list[Any]:
        self.i += 1
        out: list[Any] = []
        while True:
            self.ws()
            if self.s[self.i : self.i + 1] == "]":
                self.i += 1
                return out
            out.append(self.value(f"{path}/{len(out)}"))
            self.ws()
            c = self.s[self.i : self.i + 1]
            if c == ",":
                self.i += 1
            elif c != "]":
                raise self.error("expected ',' or ']' in a list")


def load_json5(text: str, source: str = "<string>") -> tuple[Any, dict[str, int]]:
    """Parse JSON5 text; returns the value and the line of every object key (``"a/b" -> line``)."""
    p = _Json5(text, source)
    return p.parse(), p.lines


# --- validation --------------------------------------------------------------------------------
def _walk(value: Any, known: Mapping[str, Any], path: str, lines: dict[str, int], source: str, errors: list[str]):
    if not isinstance(value, dict):
        errors.append(f"{source}:{lines.get(path, 1)}: zenoh config section {path or '(top level)'!r} must be an object, got {type(value).__name__}")
        return
    for key, sub in value.items():
        full = f"{path}/{key}" if path else key
        if key not in known:
            near = difflib.get_close_matches(key, list(known), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            errors.append(
                f"{source}:{lines.get(full, 1)}: unknown zenoh config key {full!r} "
                f"(known under {path or 'the top level'}: {', '.join(sorted(known))}){hint}"
            )
        elif isinstance(known[key], dict):
            _walk(sub, known[key], full, lines, source, errors)


def check_zenoh_config(data: Any, source: str = "<config>", lines: dict[str, int] | None = None) -> list[str]:
    """Problems of a parsed zenoh config (empty when navflow can use it), one ``file:line: ...`` each."""
    lines = lines or {}
    errors: list[str] = []
    _walk(data, KNOWN_KEYS, "", lines, source, errors)
    low = data.get("transport", {}).get("unicast", {}).get("lowlatency") if isinstance(data, dict) else None
    if low is True:
        errors.append(
            f"{source}:{lines.get('transport/unicast/lowlatency', 1)}: transport/unicast/lowlatency=true "
            "silently drops payloads of ~50 KB and more (camera frames); remove it"
        )
    return errors


def config_path(cfg: str | Path, base_dir: str | Path | None) -> Path:
    """A host's ``zenoh_config`` as a path: ``~`` expanded, a relative one taken from ``base_dir``
    (the folder of the pipeline file that set it); what ``navflow check`` and the run both read."""
    p = Path(cfg).expanduser()
    return p if p.is_absolute() or base_dir is None else Path(base_dir) / p


def read_zenoh_config(path: str | Path) -> dict[str, Any]:
    """Read and check a user's zenoh config file (JSON5); raises ZenohConfigError listing every problem."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ZenohConfigError(f"{p}: cannot read zenoh config file: {e.strerror}") from e
    except UnicodeDecodeError as e:
        raise ZenohConfigError(f"{p}: zenoh config file is not UTF-8 text ({e.reason} at byte {e.start})") from e
    data, lines = load_json5(text, str(p))
    errors = check_zenoh_config(data, str(p), lines) or zenoh_value_problems(data, str(p), lines)
    if errors:
        raise ZenohConfigError("\n".join(errors))
    return data


def zenoh_value_problems(data: Mapping[str, Any], source: str = "<config>",
                         lines: dict[str, int] | None = None) -> list[str]:
    """The values zenoh itself refuses (``mode: "rooter"``, ``lease: "abc"``), one
    ``file:line: ...`` each. Known keys with a wrong value pass :func:`check_zenoh_config`, and
    zenoh's own error names no key, so each setting is tried alone to find the one it means.
    Imports zenoh (only for a host that has a config file)."""
    import zenoh

    lines = lines or {}

    def leaves(value: Any, path: tuple[str, ...]):
        if isinstance(value, dict) and value:
            for k, v in value.items():
                yield from leaves(v, path + (k,))
        elif path:
            yield path, value

    try:
        cfg = zenoh.Config.from_json5(json.dumps(data))
    except zenoh.ZError as e:
        whole = str(e)
    else:
        return _read_back_problems(cfg, leaves(data, ()), source, lines)
    out = []
    for path, value in leaves(data, ()):
        one: Any = value
        for k in reversed(path):
            one = {k: one}
        try:
            zenoh.Config.from_json5(json.dumps(one))
        except zenoh.ZError as e:
            key = "/".join(path)
            out.append(f"{source}:{lines.get(key, 1)}: zenoh refuses {key} = {json.dumps(value)}: {zenoh_error_text(e)}")
    return out or [f"{source}:1: zenoh rejected the config: {zenoh_error_text(RuntimeError(whole))}"]


#: numbers zenoh accepts as 0 but that cannot work: a 0 ms lease expires every link at once (the
#: peers see each other "lost" within seconds), 0 keep-alives per lease divide it by zero, a 0-byte
#: batch carries nothing
POSITIVE_KEYS = {
    "transport/link/tx/lease": "the link lease (ms)",
    "transport/link/tx/keep_alive": "the keep-alives per lease",
    "transport/link/tx/batch_size": "the batch size (bytes)",
}


def _read_back_problems(cfg: Any, leaves: Any, source: str, lines: dict[str, int]) -> list[str]:
    """The numbers of a config zenoh accepted but reads otherwise than written: zenoh 1.10 clamps
    an out-of-range number to its type's range without a word (``lease: -5`` is read as 0,
    ``batch_size: 70000`` as 65535, ``lease: 1.5`` as 1), and takes 0 where it cannot work
    (:data:`POSITIVE_KEYS`). One ``file:line: ...`` each."""
    out = []
    for path, value in leaves:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        key = "/".join(path)
        try:
            got = json.loads(cfg.get_json(key))
        except Exception:  # noqa: BLE001 - a per-mode map's leaf, a plugin's key: not readable by path
            continue
        at = f"{source}:{lines.get(key, 1)}"
        if isinstance(got, (int, float)) and not isinstance(got, bool) and got != value:
            out.append(f"{at}: zenoh would read {key} = {json.dumps(value)} as {json.dumps(got)} (it clamps a "
                       f"number outside the key's range silently): write a value zenoh keeps")
        elif key in POSITIVE_KEYS and value <= 0:
            out.append(f"{at}: {key} = {json.dumps(value)}: {POSITIVE_KEYS[key]} must be > 0")
    return out


# --- what navflow sets -------------------------------------------------------------------------
def _endpoints(entry: Mapping[str, Any], key: str, host: str) -> list[str]:
    eps = entry.get(key) or []
    if isinstance(eps, str):
        eps = [eps]
    if not isinstance(eps, list):
        raise ZenohConfigError(f"hosts.{host}.{key}: expected a list of endpoints like 'tcp/127.0.0.1:7447', got {eps!r}")
    bad = [e for e in eps if not (isinstance(e, str) and _ENDPOINT.match(e))]
    if bad:
        raise ZenohConfigError(
            f"hosts.{host}.{key}: {bad!r} are not zenoh endpoints '<proto>/<address>' (e.g. 'tcp/127.0.0.1:7447')"
        )
    for e in eps:
        why = _address_problem(e)
        if why:
            raise ZenohConfigError(f"hosts.{host}.{key}: {e!r}: {why}")
    return list(eps)


#: the link protocols of the eclipse-zenoh wheel (1.10): an endpoint with another one opens with
#: "Unicast not supported for <proto> protocol" (unixpipe, serial and vsock are not built in)
PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream")


def _address_problem(endpoint: str) -> str | None:
    """What is wrong with the ``host:port`` of an IP endpoint (tcp, udp, tls, quic, ws), or None.

    zenoh only finds these when the session opens (``navflow run``, after the nodes' checks), with
    a Rust error naming no host: ``tcp/127.0.0.1:99999``, ``tcp/999.1.1.1:7447``, a missing port.
    Host names are not resolved here (that needs the network the run will have).
    """
    proto, _, rest = endpoint.partition("/")
    if proto not in PROTOCOLS:
        from nav_core.errors import nearest

        near = nearest(proto, PROTOCOLS)
        return (f"protocol {proto!r} is not one this zenoh can open ({', '.join(PROTOCOLS)})"
                + (f"; did you mean {near!r}?" if near else ""))
    if proto not in ("tcp", "udp", "tls", "quic", "ws"):
        return None
    addr = re.split(r"[#?]", rest, maxsplit=1)[0]
    host, sep, port = addr.rpartition(":")
    if not sep or not host or addr.endswith("]"):  # 'tcp/[::1]': the last ':' is the address's
        return f"no port: write {proto}/<address>:<port>, e.g. {proto}/127.0.0.1:7447"
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        return f"port {port!r} is not a number in 0-65535"
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if re.fullmatch(r"\d+\.\d+\.\d+\.\d+", host) or ":" in host:  # (a short form like 127.1 is left to zenoh)
        import ipaddress

        try:
            ipaddress.ip_address(host)
        except ValueError:
            return f"{host!r} is not an IP address"
    return None


def host_entry(entry: Any) -> Mapping[str, Any]:
    """A ``hosts:`` entry as a plain mapping (accepts a ``schemas.pipeline.HostSpec`` or a dict)."""
    if entry is None:
        return {}
    dump = getattr(entry, "model_dump", None)
    return dump() if callable(dump) else entry


def navflow_settings(
    hosts: Mapping[str, Mapping[str, Any]] | None, host: str | None, user: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The ``{zenoh key: value}`` navflow inserts into the config of ``host``.

    Parameters
    ----------
    hosts : the pipeline's ``hosts:`` map, ``{name: {listen: [...], connect: [...],
        multicast_scouting: bool, ...}}`` (dicts or ``HostSpec`` models; other keys belong to the
        runtime and are ignored here). ``None`` or empty: a single-host run with no listen/connect
        endpoints set.
    host : the name of this process's host in ``hosts``.
    user : the user's (checked) zenoh config, whose ``mode`` and multicast scouting win.
    """
    user = user or {}
    out: dict[str, Any] = {}
    entry: Mapping[str, Any] = {}
    if hosts:
        if host not in hosts:
            raise ZenohConfigError(f"host {host!r} is not in the pipeline's hosts: map (known: {', '.join(sorted(hosts))})")
        entry = host_entry(hosts[host])
        if not isinstance(entry, Mapping):
            raise ZenohConfigError(f"hosts.{host}: expected a mapping with listen/connect lists, got {entry!r}")
    if "mode" not in user:
        out["mode"] = "peer"
    if entry.get("multicast_scouting"):
        out["scouting/multicast/enabled"] = True
    elif "enabled" not in user.get("scouting", {}).get("multicast", {}):
        out["scouting/multicast/enabled"] = False
    if hosts:
        listen = _endpoints(entry, "listen", host)
        connect = _endpoints(entry, "connect", host)
        if listen or "listen" not in user:
            out["listen/endpoints"] = listen
        if connect or "connect" not in user:
            out["connect/endpoints"] = connect
    return out


def build_config(
    hosts: Mapping[str, Mapping[str, Any]] | None = None,
    host: str | None = None,
    config_file: str | Path | None = None,
):
    """The ``zenoh.Config`` of one navflow process.

    Parameters
    ----------
    hosts, host : see :func:`navflow_settings`.
    config_file : optional user zenoh config (JSON5), checked by :func:`read_zenoh_config` first;
        navflow's settings are inserted on top of it.

    Returns
    -------
    zenoh.Config

    Examples
    --------
    >>> cfg = build_config({"a": {"listen": ["tcp/127.0.0.1:7447"]}}, "a")
    >>> json.loads(cfg.get_json("scouting/multicast/enabled"))
    False
    """
    import zenoh  # lazy: navflow check / --help never load zenoh

    user: dict[str, Any] = {}
    if config_file is not None:
        user = read_zenoh_config(config_file)
        try:
            cfg = zenoh.Config.from_json5(json.dumps(user))
        except zenoh.ZError as e:
            raise ZenohConfigError(f"{config_file}: zenoh rejected the config: {e}") from e
    else:
        cfg = zenoh.Config()
    for key, value in navflow_settings(hosts, host, user).items():
        try:
            cfg.insert_json5(key, json.dumps(value))
        except zenoh.ZError as e:
            raise ZenohConfigError(f"zenoh rejected {key}={json.dumps(value)}: {e}") from e
    return cfg
