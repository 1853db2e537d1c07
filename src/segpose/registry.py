"""The plugin registry: discovery through entry points, lookup by kind and name.

The registry is built by :func:`get_registry` on first use (never at import),
from every module registered under the entry-point group ``segpose``. The core
never imports a plugin by name.

* a plugin module that fails to import becomes a :class:`PluginLoadWarning`
  naming it, and every other plugin still works;
* an unknown name raises :class:`~segpose.errors.UnknownPluginError` listing
  what is installed;
* two classes registered under one kind and name raise
  :class:`~segpose.errors.PluginError` naming both origins when that name is
  used (the other plugins stay usable).
"""

from __future__ import annotations

import importlib.metadata as md
import warnings
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import pluggy

from . import hookspecs
from .base import PLUGIN_KINDS, Component
from .errors import PluginError, UnknownPluginError

ENTRY_POINT_GROUP = "segpose"

_HOOK_OF_KIND = {
    "prefilter": "segpose_register_prefilters",
    "estimator": "segpose_register_estimators",
    "dataset": "segpose_register_datasets",
}


class PluginLoadWarning(UserWarning):
    """A plugin module could not be imported or registered; it is skipped."""


@dataclass(frozen=True)
class PluginInfo:
    """One registered plugin class and where it came from."""

    kind: str
    name: str
    cls: type[Component]
    origin: str  # entry point (or registration) name
    distribution: str  # distribution that provides it, or "<local>"
    version: str

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description: kind, name, version, origin, parameters, summary."""
        params = []
        for pname, default in self.cls.param_defaults().items():
            params.append(
                {
                    "name": pname,
                    "default": None if default is _EMPTY else _jsonable(default),
                    "required": default is _EMPTY,
                }
            )
        doc = (self.cls.__doc__ or "").strip().splitlines()
        return {
            "kind": self.kind,
            "name": self.name,
            "version": self.version,
            "origin": f"{self.distribution}:{self.origin}",
            "class": f"{self.cls.__module__}.{self.cls.__qualname__}",
            "summary": doc[0] if doc else "",
            "parameters": params,
            "notes": getattr(self.cls, "plugin_notes", ""),
        }


_EMPTY = __import__("inspect").Parameter.empty


def _jsonable(v: Any) -> Any:
    if isinstance(v, int | float | str | bool) or v is None:
        return v
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    return repr(v)


class Registry:
    """Plugins by kind and name, filled from pluggy hook implementations."""

    def __init__(self) -> None:
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self.pm.add_hookspecs(hookspecs)
        self._plugins: dict[str, dict[str, PluginInfo]] = {k: {} for k in PLUGIN_KINDS}
        self._conflicts: dict[tuple[str, str], list[PluginInfo]] = {}
        self.load_errors: dict[str, str] = {}

    # -- filling -------------------------------------------------------------
    def load_entry_points(self, group: str = ENTRY_POINT_GROUP) -> None:
        """Import and register every module of the entry-point group."""
        for ep in sorted(md.entry_points(group=group), key=lambda e: e.name):
            dist = ep.dist.name if ep.dist is not None else "<unknown>"
            version = ep.dist.version if ep.dist is not None else "0"
            try:
                module = ep.load()
            except Exception as exc:  # any import failure disables only this plugin
                msg = f"{type(exc).__name__}: {exc}"
                self.load_errors[ep.name] = msg
                warnings.warn(
                    f"segpose plugin {ep.name!r} (from {dist}, {ep.value}) failed to import and is "
                    f"skipped: {msg}",
                    PluginLoadWarning,
                    stacklevel=2,
                )
                continue
            self.register_module(module, origin=ep.name, distribution=dist, version=version)

    def register_module(
        self,
        module: object,
        *,
        origin: str | None = None,
        distribution: str = "<local>",
        version: str = "0",
    ) -> None:
        """Register one plugin module (or object with hook implementations).

        Used by :meth:`load_entry_points`, and by tests or notebooks to add a
        plugin that is not installed.
        """
        origin = str(origin or getattr(module, "__name__", repr(module)))
        if self.pm.is_registered(module):
            return
        try:
            self.pm.register(module, name=f"{distribution}:{origin}")
            self.pm.check_pending()
        except Exception as exc:
            if self.pm.is_registered(module):
                self.pm.unregister(module)
            self.load_errors[origin] = f"{type(exc).__name__}: {exc}"
            warnings.warn(
                f"segpose plugin {origin!r} (from {distribution}) is skipped: {exc}",
                PluginLoadWarning,
                stacklevel=2,
            )
            return
        impls = {
            kind: getattr(self.pm.hook, hook).get_hookimpls()
            for kind, hook in _HOOK_OF_KIND.items()
        }
        for kind, hook in _HOOK_OF_KIND.items():
            for impl in impls[kind]:
                if impl.plugin is not module:
                    continue
                try:
                    impl.function(register=self._registrar(kind, origin, distribution, version))
                except Exception as exc:
                    self.load_errors[origin] = f"{type(exc).__name__}: {exc}"
                    warnings.warn(
                        f"segpose plugin {origin!r} (from {distribution}) failed in {hook}: {exc}",
                        PluginLoadWarning,
                        stacklevel=2,
                    )

    def _registrar(self, kind: str, origin: str, distribution: str, version: str) -> Any:
        base = PLUGIN_KINDS[kind]

        def register(cls: type) -> None:
            if not (isinstance(cls, type) and issubclass(cls, base)):
                raise PluginError(
                    f"{origin}: {_HOOK_OF_KIND[kind]} registered {cls!r}, which is not a subclass "
                    f"of segpose.{base.__name__}"
                )
            name = getattr(cls, "name", "")
            if not name or name != name.strip() or not isinstance(name, str):
                raise PluginError(f"{origin}: {cls.__qualname__} has no valid `name` attribute")
            cls._param_names()  # rejects *args / **kwargs early
            info = PluginInfo(kind, name, cls, origin, distribution, cls.version or version)
            existing = self._plugins[kind].get(name)
            if existing is not None and existing.cls is not cls:
                self._conflicts.setdefault((kind, name), [existing]).append(info)
                return
            self._plugins[kind][name] = info

        return register

    # -- lookup --------------------------------------------------------------
    def info(self, kind: str, name: str) -> PluginInfo:
        """The :class:`PluginInfo` of plugin ``name`` of ``kind``."""
        if kind not in self._plugins:
            raise PluginError(f"unknown plugin kind {kind!r}; kinds: {sorted(self._plugins)}")
        if (kind, name) in self._conflicts:
            who = ", ".join(
                f"{i.cls.__module__}.{i.cls.__qualname__} (from {i.distribution}:{i.origin})"
                for i in self._conflicts[(kind, name)]
            )
            raise PluginError(
                f"two or more {kind} plugins are registered under the name {name!r}: {who}. "
                "Uninstall one of them or rename its class's `name`."
            )
        try:
            return self._plugins[kind][name]
        except KeyError:
            installed = ", ".join(sorted(self._plugins[kind])) or "none"
            hint = ""
            if self.load_errors:
                hint = f" (plugins that failed to load: {', '.join(sorted(self.load_errors))})"
            raise UnknownPluginError(
                f"no {kind} plugin named {name!r}; installed {kind}s: {installed}{hint}"
            ) from None

    def get(self, kind: str, name: str) -> type[Component]:
        """The class of plugin ``name`` of ``kind``."""
        return self.info(kind, name).cls

    def create(self, kind: str, name: str, **params: Any) -> Component:
        """A validated instance of plugin ``name`` with ``params``."""
        cls = self.get(kind, name)
        allowed = cls._param_names()
        unknown = sorted(set(params) - set(allowed))
        if unknown:
            from .errors import ParameterError

            raise ParameterError(
                name, unknown[0], f"unknown parameter; {name} accepts {allowed or 'no parameters'}"
            )
        obj = cls(**params)
        obj.validate()
        return obj

    def names(self, kind: str) -> list[str]:
        """Sorted names of the usable plugins of ``kind``."""
        return sorted(n for n in self._plugins[kind] if (kind, n) not in self._conflicts)

    def all(self) -> list[PluginInfo]:
        """Every registered plugin (conflicting ones included), by kind then name."""
        out = [i for kind in self._plugins for i in self._plugins[kind].values()]
        for infos in self._conflicts.values():
            out.extend(infos[1:])
        return sorted(out, key=lambda i: (i.kind, i.name, i.distribution))

    def conflicts(self) -> dict[tuple[str, str], list[PluginInfo]]:
        """Kind and name pairs registered more than once."""
        return dict(self._conflicts)

    def versions(self) -> dict[str, str]:
        """``{"kind/name": version}`` of every usable plugin (for cache keys and manifests)."""
        return {
            f"{i.kind}/{i.name}": i.version
            for kind in self._plugins
            for i in self._plugins[kind].values()
        }


@lru_cache(maxsize=1)
def get_registry() -> Registry:
    """The process-wide registry, built from entry points on first call."""
    reg = Registry()
    reg.load_entry_points()
    return reg


def reset_registry() -> None:
    """Forget the process-wide registry (the next :func:`get_registry` rebuilds it)."""
    get_registry.cache_clear()
