"""Registers the flow solver, its collision models and the geometries (entry point ``flowsolvers``)."""
from core.hookspecs import hookimpl
from core.registry import BenchmarkSpec, ComponentSpec
from flowsolvers import collision, geometry, lbm

LBM_CITATION = "Sec. III A of the study (Biomicrofluidics 15, 044102, 2021); Guo et al., PRE 65, 046308 (2002)"


@hookimpl
def squeezelab_components():
    return [
        ComponentSpec(kind="flow_solver", name="lbm-d3q19", factory=lbm.make_lbm, config_cls=lbm.LBMConfig,
                      summary="D3Q19 lattice Boltzmann, Guo forcing, halfway bounce-back, periodic in x",
                      citation=LBM_CITATION, requires={"collision": "trt", "geometry": "channel"},
                      compile_ahead=lbm.compile_kernel_ahead),
        ComponentSpec(kind="collision", name="bgk", factory=collision.make_bgk, config_cls=None,
                      summary="single relaxation time (the study's Eq. 3)", citation="Bhatnagar, Gross, Krook 1954"),
        ComponentSpec(kind="collision", name="trt", factory=collision.make_trt, config_cls=collision.TRTConfig,
                      summary="two relaxation times, magic parameter 3/16 by default",
                      citation="Ginzburg, Verhaeghe, d'Humieres, Commun. Comput. Phys. 3, 427 (2008)"),
        ComponentSpec(kind="geometry", name="channel", factory=geometry.make_channel,
                      config_cls=geometry.ChannelConfig,
                      summary="the study's channel with a centred constriction (Fig. 1, Table I, Eq. 1)"),
        ComponentSpec(kind="geometry", name="slab", factory=geometry.make_slab, config_cls=geometry.SlabConfig,
                      summary="two parallel plates (plane Poiseuille, Couette with moving plates)"),
        ComponentSpec(kind="geometry", name="duct", factory=geometry.make_duct, config_cls=geometry.DuctConfig,
                      summary="straight rectangular duct, periodic in x"),
        ComponentSpec(kind="geometry", name="periodic-box", factory=geometry.make_box,
                      config_cls=geometry.BoxConfig, summary="fully periodic box, no walls"),
    ]


@hookimpl
def squeezelab_benchmarks():
    from flowsolvers import bench
    return [BenchmarkSpec(name="lbm", summary="MLUPS of the stream-collide step",
                          add_arguments=bench.add_arguments, run=bench.run)]
