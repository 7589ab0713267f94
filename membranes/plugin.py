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
        ComponentSpec(kind="membrane_model", name="skalak", factory=model.make_skalak,
                      config_cls=model.SkalakModelConfig,
                      summary="Skalak strain-hardening law on each triangle (G_s, C) in place of the edge springs; "
                              "area, bending and volume terms as configured",
                      citation="Skalak et al., Biophys. J. 13, 245 (1973); Barthes-Biesel et al., JFM 460, 211 (2002)"),
        ComponentSpec(kind="membrane_model", name="neohookean-continuum", factory=model.make_neohookean_continuum,
                      config_cls=model.MembraneModelConfig,
                      summary="neo-Hookean law on each triangle (exact continuum law, G_s) in place of the edge "
                              "springs; area, bending and volume terms as configured",
                      citation="Barthes-Biesel et al., JFM 460, 211 (2002)"),
    ]


@hookimpl
def squeezelab_benchmarks():
    from membranes import bench
    return [BenchmarkSpec(name="membrane", summary="membrane forces + coupling per step (us), and a coupled step",
                          add_arguments=bench.add_arguments, run=bench.run)]
