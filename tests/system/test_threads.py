"""The threaded kernels split their work by numba's pool, so a run whose active threads change mid-way (what
core.threads.ThreadGovernor does on a busy machine) equals the run on all threads, bit for bit."""
import numba
import numpy as np
import pytest

from core.threads import ThreadGovernor, partitions
from tests.conftest import lattice_units


def coupled_scene():
    return {"units": lattice_units(0.53),
            "components": {"flow_solver": "lbm-d3q19", "geometry": "channel", "membrane_model": "oif-neohookean",
                           "fluid_coupling": "friction-ibm", "contact": ["soft-sphere-wall", "morse"]},
            "fluid": {"driving": {"mode": "body_force", "body_force": [3e8, 0.0, 0.0]}},
            "geometry": {"length": 30e-6, "width": 12e-6, "depth": 12e-6, "constriction_length": 8e-6,
                         "constriction_width": 6e-6},
            "fluid_coupling": {"stencil": "delta4", "scale": 10.0},
            "membrane_model": {"cell": {"vertices": 300, "radius": 4e-6, "center": [8e-6, 6e-6, 6e-6]},
                               "nucleus": {"vertices": 0, "radius": 2e-6, "center": [8e-6, 6e-6, 6e-6]}}}


@pytest.mark.skipif(partitions() < 2, reason="needs a numba pool of at least 2 threads")
def test_changing_the_active_threads_mid_run_changes_no_bit(make_sim, monkeypatch):
    monkeypatch.setenv("SQUEEZELAB_THREADS", "fixed")
    states = []
    for toggle in (False, True):
        sim = make_sim(coupled_scene())
        assert numba.get_num_threads() == partitions()
        for k in range(6):
            if toggle:
                numba.set_num_threads(1 if k % 2 == 0 else partitions())
            sim.run(steps=25)
        numba.set_num_threads(partitions())
        cell = sim.components["membrane_model"].membranes[0]
        states.append((cell.x.copy(), cell.v.copy(), sim.components["flow_solver"].populations().copy()))
    for a, b in zip(*states):
        assert np.array_equal(a, b)
    assert np.abs(states[0][1]).max() > 0                             # the cell moved


def test_the_governor_leaves_the_cores_others_use():
    g = ThreadGovernor.__new__(ThreadGovernor)
    g.pool = 4
    assert g.threads_for(others=0.1, cpus=4) == 4                     # an idle machine: the whole pool
    assert g.threads_for(others=1.0, cpus=2) == 1                     # one of two cores busy elsewhere
    assert g.threads_for(others=3.6, cpus=4) == 1                     # never fewer than one
    assert g.threads_for(others=0.0, cpus=16) == 4                    # never more than the pool
