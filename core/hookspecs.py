"""The whole plugin API of squeezelab on one page.

A plugin is a module (or object) with functions marked ``@core.hookimpl``. It is found through the
entry-point group ``squeezelab``; squeezelab's own components are registered the same way, from its
own pyproject.toml. Hooks are called while a simulation is being built or the CLI is being set up,
never inside the time loop.

Example of a third-party plugin module::

    import attrs
    from core import hookimpl
    from core.registry import ComponentSpec

    @attrs.frozen(kw_only=True)
    class MyCollisionConfig:
        magic_parameter: float = 0.25

    @hookimpl
    def squeezelab_components():
        return [ComponentSpec(kind="collision", name="my-trt", factory=make, config_cls=MyCollisionConfig,
                              summary="TRT with another magic parameter")]

and in its pyproject.toml::

    [project.entry-points.squeezelab]
    my_plugin = "my_package.plugin"
"""
from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("squeezelab")
hookimpl = pluggy.HookimplMarker("squeezelab")


@hookspec
def squeezelab_components():
    """Return an iterable of :class:`core.registry.ComponentSpec` this plugin provides.

    Each spec names a kind (``flow_solver``, ``collision``, ``geometry``, ``membrane_model``,
    ``fluid_coupling``, ``contact``, ``integrator``, ``pore_model``, ``loading_model``, ``reporter``,
    ``protocol``: the run's stages, core.protocols.RunProtocol),
    a name unique within the kind, a factory ``factory(config, context) -> component`` and the attrs
    class of its options (its scene table). Two plugins giving the same (kind, name) is an error.
    """


@hookspec
def squeezelab_benchmarks():
    """Return an iterable of :class:`core.registry.BenchmarkSpec`: targets of ``squeezelab bench``."""


@hookspec
def squeezelab_commands():
    """Return an iterable of :class:`core.registry.CommandSpec`: extra ``squeezelab`` subcommands."""


@hookspec
def squeezelab_fidelity_charts():
    """Return a dict ``{name: path}`` of speed-accuracy charts (``chart.csv`` files of ``squeezelab chart``)
    that a scene's ``[fidelity] mode = "auto"`` may choose its setting from (``chart = NAME``)."""


@hookspec
def squeezelab_scenes():
    """Return a dict ``{name: path}`` of scene files this plugin ships. ``squeezelab run NAME`` (and every
    command that takes a scene) accepts such a name where no file of that name exists, so scenes work
    from an installed wheel as well as from the source tree."""
