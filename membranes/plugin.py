"""Registers the membrane models (entry point ``membranes``)."""
from core.hookspecs import hookimpl
from core.registry import BenchmarkSpec, ComponentSpec
from membranes import model


@hookimpl
def squeezelab_components():
    return [
        ComponentSpec(kind="membrane_model", name="oif-neohookean", factory=model.make_oif,
                      config_cls=model.MembraneModelConfig,
                      summary="spring network: neo-Hookean stretching, local/global area, bending, volume (Eq. 7-11)",
                      citation="Sec. III B of the study; Cimrak et al., Comput. Phys. Commun. 185, 900 (2014)"),
        ComponentSpec(kind="membrane_model", name="oif-linear", factory=model.make_linear,
                      config_cls=model.MembraneModelConfig,
                      summary="the same network with linear (Hookean) edge springs"),
    ]


@hookimpl
def squeezelab_benchmarks():
    from membranes import bench
    return [BenchmarkSpec(name="membrane", summary="membrane forces + coupling per step (us), and a coupled step",
                          add_arguments=bench.add_arguments, run=bench.run)]
