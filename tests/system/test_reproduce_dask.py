"""``squeezelab reproduce --scheduler ADDRESS``: the cases of a sweep run on a Dask cluster give the local
run's results, bit for bit (each case is one deterministic process, on one thread). A kernel compiled in the
process differs from the same kernel loaded from numba's cache in the last digits (core.kernel_cache), so a
first sweep fills the cache; the local and the cluster's runs then both load it."""
import h5py
import numpy as np
import pytest

from plugins.study import reproduce as R


def _scenes():
    base = {"components": {"flow_solver": "lbm-d3q19", "geometry": "channel"},
            "run": {"steps": 400, "warmup": {"enabled": False}}, "output": {"fields": False}}
    faster = dict(base, fluid={"driving": {"mode": "body_force", "body_force": [3e8, 0.0, 0.0]}})
    return {"slow": base, "fast": faster}


def _series(out_dir, name):
    path = next((out_dir / "cases").glob(f"{name}-*.h5"))
    with h5py.File(path, "r") as h5:
        return {k: h5["series"][k][:] for k in h5["series"]}


def test_cases_on_a_local_dask_cluster_equal_the_local_run(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed", reason="the [test] extra installs dask[distributed]")
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")            # the workers inherit it: one thread per case
    R.run_cases(tmp_path / "cache", _scenes(), jobs=2, log=lambda m: None)   # in fresh processes: fills the cache
    local = R.run_cases(tmp_path / "local", _scenes(), jobs=2, log=lambda m: None)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = R.run_cases(tmp_path / "dask", _scenes(), scheduler=cluster.scheduler_address,
                             log=lambda m: None)
    assert [r["status"] for r in remote] == ["finished", "finished"] == [r["status"] for r in local]
    assert all(not r["cached"] for r in remote)
    for name in ("slow", "fast"):
        a, b = _series(tmp_path / "local", name), _series(tmp_path / "dask", name)
        assert a.keys() == b.keys() and len(a["time"]) > 3
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name}: {key}")
    # the two cases differ, so the comparison above would see a case run with the wrong scene
    assert not np.array_equal(_series(tmp_path / "dask", "slow")["mean_velocity"],
                              _series(tmp_path / "dask", "fast")["mean_velocity"])
