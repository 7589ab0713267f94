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
         "integrator", "pore_model", "loading_model", "reporter", "protocol")
"""Component kinds the core knows; a scene picks one component per kind in [components]."""

DEFAULT_COMPONENTS = {"protocol": "fixed-run"}
"""kind -> the component a scene gets where it names none of that kind (and the registry has it): every run
has a run protocol, the warm-up and a main run of fixed length unless the scene names another."""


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
    compile_ahead: Callable[[Any, Any], None] | None = None
    """``compile_ahead(config, context)``: compile the kernels the component's first step calls from the scene
    alone, before (and without) building the component; core/compile_ahead.py's helper calls it first, while
    the run builds its scene. None: nothing to compile ahead of the build."""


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
        self.scenes: dict[str, str] = {}
        """name -> path of a scene file a plugin ships (``squeezelab run NAME``)."""
        self._named_by: dict[tuple[str, str], str] = {}
        self._collect()

    def _provider_of(self, plugin) -> str:
        providers = getattr(self.pm, "providers", {})
        return providers.get(id(plugin)) or self.pm.get_name(plugin) or "?"

    def _collect(self):
        for provider, result, plugin in self._call_each("squeezelab_components", with_plugin=True):
            for spec in result or ():
                if not isinstance(spec, ComponentSpec):
                    self._left_out(provider, "squeezelab_components", f"returned {spec!r}, not a ComponentSpec",
                                   plugin)
                    continue
                if spec.config_cls is not None and not attrs.has(spec.config_cls):
                    self._left_out(provider, "squeezelab_components",
                                   f"gives {spec.kind} {spec.name!r} the config class {spec.config_cls!r}, which is "
                                   "not an attrs class (@attrs.frozen(kw_only=True), core.scene reads its fields)",
                                   plugin)
                    continue
                spec = attrs.evolve(spec, provider=provider)
                key = (spec.kind, spec.name)
                if key in self._components:
                    other = self._components[key]
                    raise SceneError(f"components.{spec.kind}", spec.name,
                                     f"registered twice: by {other.provider!r} and by {provider!r}; "
                                     "uninstall one of them")
                self._components[key] = spec
        for provider, result in self._call_each("squeezelab_benchmarks"):
            for b in result or ():
                self._add_named(self.benchmarks, "benchmark", b.name, attrs.evolve(b, provider=provider), provider)
        for provider, result in self._call_each("squeezelab_commands"):
            for c in result or ():
                self._add_named(self.commands, "command", c.name, attrs.evolve(c, provider=provider), provider)
        for provider, result in self._call_each("squeezelab_fidelity_charts"):
            for name, path in (result or {}).items():
                self._add_named(self.charts, "fidelity.chart", name, str(path), provider)
        for provider, result in self._call_each("squeezelab_scenes"):
            for name, path in (result or {}).items():
                self._add_named(self.scenes, "scene", name, str(path), provider)

    def _call_each(self, hook_name: str, with_plugin: bool = False):
        """``(provider, result)`` of each implementation of a hook, in registration order, attributed to the
        distribution that registered it; with ``SQUEEZELAB_TRACE_PLUGINS`` each call and its result is printed.
        (Each implementation is called once, by itself: pluggy's combined call would lose who gave what.)"""
        trace = os.environ.get("SQUEEZELAB_TRACE_PLUGINS", "") not in ("", "0")
        for impl in getattr(self.pm.hook, hook_name).get_hookimpls():
            provider = self._provider_of(impl.plugin)
            try:
                result = impl.function()
            except Exception as e:
                said = e.args[0] if e.args and isinstance(e.args[0], str) else str(e)     # attrs: (text, ...)
                self._left_out(provider, hook_name, f"raised {type(e).__name__}: {said}", impl.plugin)
                continue
            if trace:
                print(f"squeezelab hook {hook_name} of {provider} ({impl.plugin_name}) --> {result!r}",
                      file=sys.stderr)
            expect = dict if hook_name in ("squeezelab_fidelity_charts", "squeezelab_scenes") else (list, tuple)
            if result is not None and not isinstance(result, expect):
                self._left_out(provider, hook_name, f"returned a {type(result).__name__}, not a "
                                                    f"{'dict' if expect is dict else 'list'}", impl.plugin)
                continue
            yield (provider, result, impl.plugin) if with_plugin else (provider, result)

    def _left_out(self, provider: str, hook_name: str, what: str, plugin):
        """A plugin's hook that cannot be used (``plugin_failed``): a third party's is left out with a warning."""
        plugin_failed(self.pm, plugin, provider, hook_name, what,
                      f"the squeezelab plugin {provider!r}: its hook {hook_name} {what}; it is left out")

    def _add_named(self, table: dict, what: str, name: str, value, provider: str):
        """Enter a named benchmark, command, chart or scene. A name given twice keeps the first and warns,
        naming both providers (a scene of a plugin named like one of ours must not break every command)."""
        if name in table:
            print(f"warning: the {what} {name!r} is registered by {self._named_by[what, name]!r} and again by "
                  f"{provider!r}; the second is left out (uninstall one, or rename it)", file=sys.stderr)
            return
        table[name] = value
        self._named_by[what, name] = provider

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


class PluginManager(pluggy.PluginManager):
    """pluggy's plugin manager of the ``squeezelab`` hooks, with what loading the entry points recorded."""

    def __init__(self):
        super().__init__("squeezelab")
        self.add_hookspecs(hookspecs)
        self.providers: dict[int, str] = {}
        """id(plugin) -> the distribution that registered it."""
        self.broken: list[str] = []
        """Third-party plugins, or hooks of them, that failed (left out, with a warning)."""
        self.third_party: set[int] = set()
        """id(plugin) of the plugins loaded from another distribution's entry points."""


def plugin_manager(load_entry_points: bool = True, extra_plugins=()) -> PluginManager:
    pm = PluginManager()
    providers = pm.providers
    if load_entry_points:
        only_ours = os.environ.get("SQUEEZELAB_DISABLE_PLUGIN_AUTOLOAD", "") not in ("", "0")
        entry_points = list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))
        own_modules = {ep.module for ep in entry_points
                       if ep.dist is not None and (ep.dist.metadata["Name"] or "").lower() == DISTRIBUTION}
        for ep in entry_points:
            dist = ep.dist.metadata["Name"] if ep.dist is not None else None
            if (dist or "").lower() != DISTRIBUTION and ep.module in own_modules:
                # another distribution's entry point at one of squeezelab's own plugin modules: listed first,
                # it registered squeezelab's plugin as that distribution's (its failures then warnings only)
                print(f"warning: the entry point {ep.name} = {ep.value} of {dist or '?'} names squeezelab's own "
                      "plugin module; it is left to squeezelab's entry point", file=sys.stderr)
                continue
            if only_ours and (dist or "").lower() != DISTRIBUTION:
                continue
            # an entry point's name is unique within its distribution only: keyed by both (a third party's
            # `plugins = ...` hid squeezelab's own `plugins` entry point, silently)
            name = f"{dist or '?'}:{ep.name}"
            if pm.get_plugin(name) is not None or pm.is_blocked(name):
                continue
            try:
                plugin = ep.load()
            except Exception as e:         # a broken third-party plugin must not break every command
                if (dist or "").lower() == DISTRIBUTION:
                    raise
                broken = f"{dist or '?'} (entry point {ep.name} = {ep.value})"
                print(f"warning: the squeezelab plugin {broken} failed to import and is left out: "
                      f"{type(e).__name__}: {e}", file=sys.stderr)
                pm.broken.append(broken)
                continue
            if pm.is_registered(plugin):       # the same module through a second copy of the metadata
                continue
            pm.register(plugin, name=name)
            providers[id(plugin)] = dist or ep.value
            if (dist or "").lower() != DISTRIBUTION:
                pm.third_party.add(id(plugin))
    for plugin in extra_plugins:
        pm.register(plugin)
    _check_hook_names(pm)
    return pm


def _check_hook_names(pm: PluginManager) -> None:
    """A @hookimpl whose name is no squeezelab hook (a misspelling: ``squeezelab_component``) would never be
    called: a warning naming the plugin and the hooks there are for a third party's, an error for squeezelab's
    own or a plugin given in-process. Every plugin is checked (pluggy's ``check_pending`` stops at the first)."""
    known = ", ".join(sorted(n for n in dir(hookspecs) if n.startswith("squeezelab_")))
    for name in sorted(vars(pm.hook)):
        caller = getattr(pm.hook, name)
        if not hasattr(caller, "get_hookimpls") or caller.spec is not None:
            continue
        for impl in caller.get_hookimpls():
            if getattr(impl, "optionalhook", False):
                continue
            provider = pm.providers.get(id(impl.plugin)) or pm.get_name(impl.plugin) or "?"
            what = f"implements a hook squeezelab does not have, {name!r}; it is never called (the hooks are {known})"
            plugin_failed(pm, impl.plugin, provider, name, what, f"the squeezelab plugin {provider!r} {what}")


def plugin_failed(pm: PluginManager, plugin, provider: str, where: str, what: str, warning: str) -> None:
    """A plugin that cannot be used as it is: a third party's (loaded from another distribution's entry points)
    gets ``warning`` on stderr and an entry in ``pm.broken`` (one broken plugin must not break every command);
    squeezelab's own, or a plugin given in-process, raises a SceneError naming ``where`` and ``what``."""
    if id(plugin) not in pm.third_party:
        raise SceneError(f"plugin {provider}", where, what)
    print(f"warning: {warning}", file=sys.stderr)
    pm.broken.append(f"{provider} ({where})")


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
