"""Plugin discovery through the ``navflow.plugins`` entry-point group.

Built-in and third-party plugins register the same way::

    [project.entry-points."navflow.plugins"]
    "colour.threshold" = "plugins.colour.threshold:Threshold"

Entry points are loaded lazily, on first use. A plugin that fails to import, or whose class is
malformed, becomes an error record (:attr:`Registry.errors`) shown by ``navflow plugins``; it only
breaks the pipelines that use it. ``NAVFLOW_DISABLE_PLUGINS=name,name`` blocks plugins by name.
Two installed distributions registering one name with different targets make that name an error
record naming both (which one a pipeline would get would depend on ``sys.path`` order): uninstall
one (``NAVFLOW_DISABLE_PLUGINS`` blocks the name, so both).
"""

from __future__ import annotations

import os
import traceback
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points

from nav_core.errors import exception_text
from nav_core.plugin import Plugin, check_plugin_class

GROUP = "navflow.plugins"


@dataclass
class PluginRecord:
    name: str
    target: str
    cls: type[Plugin] | None = None
    error: str | None = None
    detail: str | None = None
    blocked: bool = False

    @property
    def ok(self) -> bool:
        return self.cls is not None and self.error is None


class Registry:
    """Name -> plugin class, loaded on demand."""

    def __init__(self, extra: dict[str, type[Plugin]] | None = None, use_entry_points: bool = True,
                 extra_entry_points: list[EntryPoint] | None = None):
        self._eps: dict[str, EntryPoint] = {}
        self._records: dict[str, PluginRecord] = {}
        self._clashes: dict[str, list[str]] = {}  # name -> the different targets registered for it
        blocked = {b.strip() for b in os.environ.get("NAVFLOW_DISABLE_PLUGINS", "").split(",") if b.strip()}
        self._blocked = blocked
        if use_entry_points:
            for ep in entry_points(group=GROUP):
                first = self._eps.setdefault(ep.name, ep)
                if first.value != ep.value:  # the same target twice (a stale metadata copy) is no clash
                    targets = self._clashes.setdefault(ep.name, [_origin(first)])
                    if _origin(ep) not in targets:
                        targets.append(_origin(ep))
        for ep in extra_entry_points or ():
            self._eps[ep.name] = ep
            self._clashes.pop(ep.name, None)  # given explicitly: that one is meant
        for name, cls in (extra or {}).items():
            self._records[name] = self._check(PluginRecord(name, f"{cls.__module__}:{cls.__qualname__}", cls))

    def names(self) -> list[str]:
        return sorted(set(self._eps) | set(self._records))

    def __contains__(self, name: str) -> bool:
        return name in self._eps or name in self._records

    def record(self, name: str) -> PluginRecord:
        if name in self._records:
            return self._records[name]
        ep = self._eps[name]
        rec = PluginRecord(name, ep.value)
        if name in self._blocked:
            rec.blocked, rec.error = True, "disabled by NAVFLOW_DISABLE_PLUGINS"
        elif name in self._clashes:
            rec.error = (f"registered more than once, by {' and by '.join(self._clashes[name])}: uninstall one "
                         f"(which one loaded would depend on sys.path order)")
        else:
            try:
                rec.cls = ep.load()
            except Exception as e:  # any import failure of third-party code becomes a record
                rec.error = f"failed to load {ep.value}: {exception_text(e)}"
                rec.detail = traceback.format_exc()
            else:
                self._check(rec)
        self._records[name] = rec
        return rec

    @staticmethod
    def _check(rec: PluginRecord) -> PluginRecord:
        problems = check_plugin_class(rec.cls)
        if problems:
            rec.error = "; ".join(problems)
        return rec

    def get(self, name: str) -> type[Plugin]:
        rec = self.record(name)
        if not rec.ok:
            raise LookupError(f"plugin {name!r}: {rec.error}")
        return rec.cls  # type: ignore[return-value]

    def all_records(self) -> list[PluginRecord]:
        return [self.record(n) for n in self.names()]

    @property
    def errors(self) -> list[PluginRecord]:
        return [r for r in self.all_records() if not r.ok]


def _origin(ep: EntryPoint) -> str:
    """``ep``'s target and the distribution that declares it (``mod:Cls (dist 1.0)``)."""
    dist = getattr(ep, "dist", None)
    name = getattr(dist, "name", None) or (dist.metadata["Name"] if dist is not None else None)
    return f"{ep.value} ({name} {dist.version})" if dist is not None and name else ep.value


_default: Registry | None = None


def default_registry() -> Registry:
    global _default
    if _default is None:
        _default = Registry()
    return _default
