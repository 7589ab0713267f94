"""Registers the couplings, the integrator, the contacts, the reporters and the run protocols (entry point
``plugins``)."""
from core.hookspecs import hookimpl
from core.registry import ComponentSpec
from plugins import integrator, protocols
from plugins.contacts import pair, self_contact, tether, wall
from plugins.couplings import ibm
from plugins.reporters import shear, squeeze


@hookimpl
def squeezelab_components():
    return [
        ComponentSpec(kind="fluid_coupling", name="friction-ibm", factory=ibm.make_friction,
                      config_cls=ibm.FrictionConfig,
                      summary="friction coupling F = zeta (u - v), trilinear (the study's Eq. 18-19)",
                      citation="Sec. III C of the study; Ahlrichs & Duenweg, IJMPC 9, 1429 (1998)",
                      requires={"membrane_model": "oif-neohookean", "integrator": "velocity-verlet",
                                "flow_solver": "lbm-d3q19"}),
        ComponentSpec(kind="fluid_coupling", name="peskin-ibm", factory=ibm.make_peskin, config_cls=None,
                      summary="classical immersed boundary, 4-point delta, vertices advected with the fluid",
                      citation="Peskin, Acta Numerica 11, 479 (2002)",
                      requires={"membrane_model": "oif-neohookean", "flow_solver": "lbm-d3q19"}),
        ComponentSpec(kind="integrator", name="velocity-verlet", factory=integrator.make_velocity_verlet,
                      config_cls=None, summary="Newton's equation (Eq. 6), velocity Verlet (leapfrog form)",
                      requires={"membrane_model": "oif-neohookean"}),
        ComponentSpec(kind="contact", name="soft-sphere-wall", factory=wall.make_soft_sphere_wall,
                      config_cls=wall.SoftSphereWallConfig,
                      summary="vertex-wall repulsion U = a r^-1.2 (the study's Eq. 26)",
                      requires={"membrane_model": "oif-neohookean", "flow_solver": "lbm-d3q19"}),
        ComponentSpec(kind="contact", name="morse", factory=pair.make_morse,
                      config_cls=pair.MorseConfig,
                      summary="cell-nucleus Morse repulsion, r_cut = r_min (the study's Eq. 17), cell list",
                      requires={"membrane_model": "oif-neohookean"}),
        ComponentSpec(kind="contact", name="soft-sphere-pair", factory=pair.make_soft_sphere_pair,
                      config_cls=pair.SoftSpherePairConfig,
                      summary="cell-nucleus soft-sphere repulsion U = a r^-n, cell list",
                      requires={"membrane_model": "oif-neohookean"}),
        ComponentSpec(kind="contact", name="nucleus-tether", factory=tether.make_nucleus_tether,
                      config_cls=tether.TetherConfig,
                      summary="the nucleus held in its cell: F = -k (d - d0) between the centroids, k = 6 pi G a "
                              "(a departure from the study)",
                      citation="the elastic analogue of Stokes' drag on a sphere (correspondence principle)",
                      requires={"membrane_model": "oif-neohookean"}),
        ComponentSpec(kind="contact", name="membrane-self", factory=self_contact.make_self_contact,
                      config_cls=self_contact.SelfContactConfig,
                      summary="a membrane's vertices repelled from its own triangles beyond their ring, U = a r^-n "
                              "less its value at r_cut (a departure from the study)",
                      requires={"membrane_model": "oif-neohookean"}),
        ComponentSpec(kind="reporter", name="squeeze", factory=squeeze.make_squeeze, config_cls=squeeze.SqueezeConfig,
                      summary="cell velocity, D, H, wall distance, constriction crossings and average velocity",
                      requires={"membrane_model": "oif-neohookean", "flow_solver": "lbm-d3q19",
                                "protocol": "squeeze-passage"}),
        ComponentSpec(kind="reporter", name="shear-deformation", factory=shear.make_shear_deformation,
                      config_cls=shear.ShearDeformationConfig,
                      summary="Taylor deformation and inclination of a capsule in shear, capillary number",
                      requires={"membrane_model": "oif-neohookean", "flow_solver": "lbm-d3q19"}),
        ComponentSpec(kind="protocol", name="fixed-run", factory=protocols.make_fixed_run, config_cls=None,
                      summary="warm-up of the flow alone until steady, then run.steps / run.duration / run.until_steady"),
        ComponentSpec(kind="protocol", name="squeeze-passage", factory=protocols.make_squeeze_passage,
                      config_cls=protocols.SqueezePassageConfig,
                      summary="warm-up, then the cell's passage until it has left the constriction, the body force "
                              "iterated (secant) to a target average velocity",
                      citation="Sec. II of the study (V1-V3 reached by adjusting the driving force)",
                      requires={"reporter": "squeeze", "flow_solver": "lbm-d3q19"}),
    ]


@hookimpl
def squeezelab_benchmarks():
    from core.registry import BenchmarkSpec
    from plugins.contacts import bench as wall_bench
    from plugins.study import bench, bench_compile
    return [BenchmarkSpec(name="wall", summary="the wall contact's kernel alone on the study channel: a cell at x0 "
                                               "and pressed into the slit, microseconds per call",
                          add_arguments=wall_bench.add_arguments, run=wall_bench.run),
            BenchmarkSpec(name="squeeze", summary="the study's whole case (warm-up, velocity targeting, passage): "
                                                  "wall time and the coupled step split by operation",
                          add_arguments=bench.add_arguments, run=bench.run),
            BenchmarkSpec(name="compile", summary="a scene's first run on an empty kernel cache: the time spent "
                                                  "compiling, kernel by kernel",
                          add_arguments=bench_compile.add_arguments, run=bench_compile.run)]


@hookimpl
def squeezelab_commands():
    from core.registry import CommandSpec
    from plugins.study import chart, plot, reproduce, stability_map
    return [CommandSpec(name="plot", summary="PNG figures of a squeeze run: profiles (Fig. 6(a)-(c)) and outlines "
                                             "(Fig. 5)", add_arguments=plot.add_arguments, run=plot.run),
            CommandSpec(name="chart", summary="speed against accuracy of the V2/L2/W2 case over fidelity settings "
                                              "(mesh, grid, precision, coupling, collision): PNG + CSV",
                        add_arguments=chart.add_arguments, run=chart.run),
            CommandSpec(name="reproduce", summary="the study's sweep (velocity, width, length, simple cell): "
                                                  "figures, summary table and trend report",
                        add_arguments=reproduce.add_arguments, run=reproduce.run),
            CommandSpec(name="stability-map", summary="where the methods fail (LB tau and Mach, integrator, friction, "
                                                      "mesh vs grid, contact), run against the guard: PNG + CSV",
                        add_arguments=stability_map.add_arguments, run=stability_map.run)]


@hookimpl
def squeezelab_fidelity_charts():
    from pathlib import Path
    data = Path(__file__).resolve().parent / "data"
    # `squeezelab chart` on the study's V2/L2/W2 case (README, "Speed against accuracy"), and the grid
    # ladder at tau 0.59 against its 0.3 um, 6000-vertex point (docs/grid_chart.py; README, "Grid convergence")
    return {"study": data / "study_chart.csv", "study-grid": data / "grid_chart.csv"}


@hookimpl
def squeezelab_scenes():
    from plugins import SCENE_DIR
    # the study's scenes by file stem: `squeezelab run study_squeeze` works from any folder and from a wheel
    return {p.stem: p for p in sorted(SCENE_DIR.glob("*.toml"))}
