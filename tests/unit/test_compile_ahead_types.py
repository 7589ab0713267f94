"""The flow solver's ahead-of-build compile (flowsolvers.lbm.compile_kernel_ahead, called first by the
compile-ahead helper, core/compile_ahead.py) compiles the very signature the solver's step then calls: the
types of ``stream_collide_types`` against numba's types of the arguments a real step hands the kernel."""
import numba
import pytest

from core.simulation import BuildContext
from flowsolvers import kernels, lbm
from tests.unit.test_aa_streaming import channel, slab

SHAPE = (81, 6, 3)
"""Lines of 81 nodes: one block of 88, the study case's kernel (no extra compile)."""


def _record(dispatcher, seen):
    def call(*args):
        seen.append(tuple(numba.typeof(a) for a in args))
        return dispatcher(*args)
    return call


@pytest.mark.parametrize("streaming, coupled, rates, scene", [
    ("two-array", False, False, "slab"), ("aa", False, False, "slab"), ("two-array", True, False, "slab"),
    ("aa", True, False, "slab"), ("two-array", True, True, "slab"), ("two-array", True, False, "channel-f32")])
def test_the_types_compiled_ahead_are_those_a_step_passes(make_sim, streaming, coupled, rates, scene):
    """Uncoupled and coupled, both streaming patterns, per-node rates (an inner viscosity), float32 (the
    channel of tests/unit/test_aa_streaming.py, whose kernel is compiled there)."""
    table = slab(SHAPE, "trt", "f64", streaming) if scene == "slab" else channel("f32", streaming)
    solver = make_sim(table).components["flow_solver"]
    if coupled:                                   # what a fluid coupling asks for when it is built
        solver.request_force_field()
        solver.request_velocity_field()
    if rates:                                     # what an inner fluid asks for
        solver.request_rate_fields()
    seen = []
    steps = [solver.kernel.shift, solver.kernel.local] if streaming == "aa" else [solver.kernel]
    for s in steps:
        s.kernel = _record(s.kernel, seen)
    for _ in range(2):                            # AA: both of its steps
        solver.step()
    assert seen and all(t == lbm.stream_collide_types(solver.dtype, coupled, rates) for t in seen), seen


def test_compile_kernel_ahead_compiles_the_solvers_signature_for_its_grid(make_sim, monkeypatch):
    """From the scene alone (no solver built): the kernel of the grid's block length holds the step's
    signature afterwards (a kernel object of its own: no other test's call counts), and the step then
    compiles nothing more."""
    from core.registry import default_registry
    from core.scene import load_scene
    monkeypatch.setattr(kernels, "_LOADED", {})           # a fresh kernel object, without signatures
    assert not kernels.stream_collide_kernel("f64", kernels.block_length(SHAPE[0])).signatures
    monkeypatch.setattr(kernels, "_LOADED", {})
    registry = default_registry()
    scene = load_scene(slab(SHAPE, "trt", "f64", "two-array"), registry)
    lbm.compile_kernel_ahead(scene.configs["flow_solver"], BuildContext(scene, registry))
    kernel = kernels.stream_collide_kernel("f64", kernels.block_length(SHAPE[0]))
    assert lbm.stream_collide_types(lbm.DTYPES["f64"], False) in kernel.signatures
    before = list(kernel.signatures)
    solver = make_sim(slab(SHAPE, "trt", "f64", "two-array")).components["flow_solver"]
    solver.step()
    assert solver.kernel.kernel is kernel and list(kernel.signatures) == before


@pytest.mark.parametrize("overrides, coupled, rates", [
    ([], True, False), (["membrane_model.cell.inner_viscosity=0.01"], True, True),
    (["membrane_model.nucleus.inner_viscosity=0.02"], True, True)])
def test_compile_kernel_ahead_reads_coupling_and_inner_viscosity_from_the_scene(monkeypatch, overrides, coupled,
                                                                                rates):
    """The study scene (a fluid coupling: the force and velocity fields) with and without a membrane's inner
    viscosity (per-node rates): what compile_kernel_ahead asks for, recorded instead of compiled."""
    from core.registry import default_registry
    from core.scene import load_scene
    from plugins import SCENE_DIR
    asked = []

    class Recorder:
        def __init__(self, precision, shape, threads=None, pattern="pull", unroll=None, variable_rates=False):
            asked.append((precision, shape, variable_rates))
            self.kernel = self

        def compile(self, types):
            asked.append(types)

    monkeypatch.setattr(kernels, "StreamCollide", Recorder)
    registry = default_registry()
    scene = load_scene(SCENE_DIR / "study_squeeze.toml", registry, overrides)
    lbm.compile_kernel_ahead(scene.configs["flow_solver"], BuildContext(scene, registry))
    nx, ny, nz = BuildContext(scene, registry).component("geometry").solid.shape
    steps = 2 if scene.configs["flow_solver"].streaming == "aa" else 1     # AA: its two steps (one kernel)
    assert asked == steps * [("f64", (nz, ny, nx), rates), lbm.stream_collide_types(lbm.DTYPES["f64"], coupled,
                                                                                    rates)]

