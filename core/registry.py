"""Component registry on pluggy: discovery from the ``squeezelab`` entry-point group, lookup by kind/name.

* ``SQUEEZELAB_DISABLE_PLUGIN_AUTOLOAD=1`` loads only the entry points of the squeezelab distribution
  itself (hermetic runs); third-party plugins are then skipped.
* ``SQUEEZELAB_TRACE_PLUGINS=1`` prints every hook call and its result.
"""
from __future__ import annotations

import importlib.metadata
import os
import sys
from typing import Any, Callable

import attrs
import pluggy

from core import hookspecs
from core.errors import SceneError

ENTRY_POINT_GROUP = "squeezelab"
DISTRIBUTION = "squeezelab"

KINDS = ("flow_solver", "collision", "geometry", "membrane_model", "fluid_coupling", "contact",
         "integrator", "pore_model", "loading_model", "reporter")
"""Component kinds the core knows; a scene picks one component per kind in [components]."""


def normalise(name: str) -> str:
    return name.strip().lower().replace("_", "-")


@attrs.frozen(kw_only=True)
class ComponentSpec:
    """A registration record: what a plugin offers for one (kind, name)."""

    kind: str = attrs.field(validator=attrs.validators.in_(KINDS))
    name: str = attrs.field(converter=normalise)
    factory: Callable[[Any, Any], Any]
    """``factory(config, context) -> component``; context is a core.simulation.BuildContext."""
    config_cls: type | None = None
    """attrs class of the component's scene table (SI units); None if it takes no options."""
    summary: str = ""
    citation: str = ""
    requires: dict = attrs.field(factory=dict)
    """kind -> default component name, for kinds this component needs (built on demand)."""
    provider: str = ""
    """Distribution that registered it (filled in by the registry)."""


@attrs.frozen(kw_only=True)
class CommandSpec:
    """An extra ``squeezelab NAME`` subcommand contributed by a plugin."""

    name: str
    summary: str
    add_arguments: Callable
    """``add_arguments(argparse.ArgumentParser)``."""
    run: Callable
    """``run(args) -> int`` (exit code)."""
    provider: str = ""


@attrs.frozen(kw_only=True)
class BenchmarkSpec(CommandSpec):
    """A target of ``squeezelab bench NAME`` (same fields as a command)."""


class Registry:
    """Every component, benchmark and command that the loaded plugins provide."""

    def __init__(self, plugin_manager: pluggy.PluginManager):
        self.pm = plugin_manager
        self._components: dict[tuple[str, str], ComponentSpec] = {}
        self.benchmarks: dict[str, BenchmarkSpec] = {}
        self.commands: dict[str, CommandSpec] = {}
        self.charts: dict[str, str] = {}
        """name -> path of a speed-accuracy chart (``[fidelity] chart = NAME``)."""
        self._collect()

    def _provider_of(self, plugin) -> str:
        providers = getattr(self.pm, "squeezelab_providers", {})
        return providers.get(id(plugin)) or self.pm.get_name(plugin) or "?"

    def _collect(self):
        for impl in self.pm.hook.squeezelab_components.get_hookimpls():
            provider = self._provider_of(impl.plugin)
            for spec in impl.function() or ():
                spec = attrs.evolve(spec, provider=provider)
                key = (spec.kind, spec.name)
                if key in self._components:
                    other = self._components[key]
                    raise SceneError(f"components.{spec.kind}", spec.name,
                                     f"registered twice: by {other.provider!r} and by {provider!r}; "
                                     "uninstall one of them")
                self._components[key] = spec
        for impl in self.pm.hook.squeezelab_benchmarks.get_hookimpls():
            for b in impl.function() or ():
                self.benchmarks[b.name] = attrs.evolve(b, provider=self._provider_of(impl.plugin))
        for impl in self.pm.hook.squeezelab_commands.get_hookimpls():
            for c in impl.function() or ():
                self.commands[c.name] = attrs.evolve(c, provider=self._provider_of(impl.plugin))
        for impl in self.pm.hook.squeezelab_fidelity_charts.get_hookimpls():
            for name, path in (impl.function() or {}).items():
                if name in self.charts:
                    raise SceneError("fidelity.chart", name, f"registered twice (again by {self._provider_of(impl.plugin)!r})")
                self.charts[name] = str(path)

    def fidelity_charts(self) -> dict[str, str]:
        return dict(self.charts)

    def kinds(self) -> tuple[str, ...]:
        return KINDS

    def names(self, kind: str) -> list[str]:
        return sorted(n for k, n in self._components if k == kind)

    def get(self, kind: str, name: str, path: str | None = None) -> ComponentSpec:
        """The spec for (kind, name); an unknown name errors with the list of the available ones."""
        key = (kind, normalise(name))
        if key not in self._components:
            avail = self.names(kind)
            raise SceneError(path or f"components.{kind}", name,
                             "unknown " + kind + "; available: " + (", ".join(avail) or "none installed"))
        return self._components[key]

    def all(self) -> list[ComponentSpec]:
        return sorted(self._components.values(), key=lambda s: (KINDS.index(s.kind), s.name))


def plugin_manager(load_entry_points: bool = True, extra_plugins=()) -> pluggy.PluginManager:
    pm = pluggy.PluginManager("squeezelab")
    pm.add_hookspecs(hookspecs)
    providers: dict[int, str] = {}
    pm.squeezelab_providers = providers
    pm.squeezelab_broken = []
    """Third-party plugins that failed to import (left out, with a warning)."""
    if load_entry_points:
        only_ours = os.environ.get("SQUEEZELAB_DISABLE_PLUGIN_AUTOLOAD", "") not in ("", "0")
        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
            dist = ep.dist.metadata["Name"] if ep.dist is not None else None
            if only_ours and (dist or "").lower() != DISTRIBUTION:
                continue
            if pm.get_plugin(ep.name) is not None or pm.is_blocked(ep.name):
                continue
            try:
                plugin = ep.load()
            except Exception as e:         # a broken third-party plugin must not break every command
                if (dist or "").lower() == DISTRIBUTION:
                    raise
                broken = f"{dist or '?'} (entry point {ep.name} = {ep.value})"
                print(f"warning: the squeezelab plugin {broken} failed to import and is left out: "
                      f"{type(e).__name__}: {e}", file=sys.stderr)
                pm.squeezelab_broken.append(broken)
                continue
            pm.register(plugin, name=ep.name)
            providers[id(plugin)] = dist or ep.value
    for plugin in extra_plugins:
        pm.register(plugin)
    if os.environ.get("SQUEEZELAB_TRACE_PLUGINS", "") not in ("", "0"):
        pm.trace.root.setwriter(lambda s: print(s, file=sys.stderr, end=""))
        pm.enable_tracing()
    return pm


_DEFAULT: Registry | None = None


def default_registry(refresh: bool = False) -> Registry:
    """The registry of all installed plugins (cached)."""
    global _DEFAULT
    if _DEFAULT is None or refresh:
        reg = Registry(plugin_manager())
        if not reg.names("flow_solver"):
            raise SceneError("components.flow_solver", None,
                             "no flow solver is registered: install squeezelab (pip install -e .) so that "
                             "its entry points exist")
        _DEFAULT = reg
    return _DEFAULT
