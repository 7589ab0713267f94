"""The speed-accuracy chart: settings, the Pareto front, and the chart files from synthetic results."""
import numpy as np
import pytest

from plugins.study import chart as C


def test_pareto_front_of_a_known_point_set():
    t = [1.0, 2.0, 3.0, 4.0, 2.5]
    e = [0.5, 0.2, 0.3, 0.05, 0.2]
    # (3, 0.3) is beaten by (2, 0.2); (2.5, 0.2) by (2, 0.2); the rest form the front
    assert C.pareto(t, e).tolist() == [True, True, False, True, False]
    assert C.pareto([1.0, np.nan], [0.1, 0.0]).tolist() == [True, False]


def test_grid_settings_keep_the_lattice_relaxation_time(registry):
    from core.scene import load_scene
    taus = set()
    for name in ("study", "dx0.75", "dx0.5"):
        scene = load_scene(C.setting_scene(name), registry)
        u = scene.units
        taus.add(round(3 * 1e-6 * u.time_step / u.grid_spacing ** 2 + 0.5, 12))
    assert taus == {0.53}
    peskin = C.setting_scene("peskin")
    assert peskin["components"]["fluid_coupling"] == "peskin-ibm" and "fluid_coupling" not in peskin
    load_scene(peskin, registry)                        # a valid scene (no friction table left over)
    assert C.setting_scene("v500")["membrane_model"]["cell"]["vertices"] == 500


def test_the_longer_time_step_setting_is_the_fine_grid_at_tau_0_59(registry):
    """v3000-dx0.5-dt7.5ns: v3000-dx0.5's grid and mesh at 3 x its time step, tau = 1/2 + 3 nu dt / dx^2 = 0.59
    (nu = 1e-6 m^2/s, the scene's water), starting from v3000-dx0.5's measured forces."""
    from core.scene import load_scene
    from plugins.study import reproduce as R
    fine, fast = (load_scene(C.setting_scene(n), registry) for n in ("v3000-dx0.5", "v3000-dx0.5-dt7.5ns"))
    assert fast.units.grid_spacing == fine.units.grid_spacing == 5e-7
    assert fast.units.time_step == pytest.approx(3 * fine.units.time_step, rel=1e-12)
    assert 3 * 1e-6 * fast.units.time_step / fast.units.grid_spacing ** 2 + 0.5 == pytest.approx(0.59, abs=1e-12)
    assert C.setting_scene("v3000-dx0.5-dt7.5ns")["membrane_model"]["cell"]["vertices"] == 3000
    for case in R.CASES:
        force = R.case_scene(case, setting="v3000-dx0.5-dt7.5ns")["fluid"]["driving"]["body_force"][0]
        assert force == R.FIRST_GUESSES["v3000-dx0.5"][case]


def test_chart_files_from_synthetic_rows(tmp_path):
    rows = []
    errors = {"study": 0.01, "v500": 0.2, "v1000": 0.05, "v3000": 0.0}
    for k, (name, t) in enumerate([("study", 20.0), ("v500", 8.0), ("v1000", 12.0), ("v3000", 40.0)]):
        r = {"setting": name, "label": C.SETTINGS[name][0], "wall_time_s": t, "reference": name == "v3000"}
        for key, _ in C.OBSERVABLES:
            r[key] = 1.0 + 0.1 * k
            r[f"error_{key}"] = errors[name]
        rows.append(r)
    csv_path, png = C.write_chart(rows, tmp_path)
    text = csv_path.read_text().splitlines()
    assert len(text) == 5 and text[0].startswith("setting,label,wall_time_s")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    # the study's point is on the front here (slower than v1000 but more accurate)
    import csv
    study = next(csv.DictReader(csv_path.open()))
    assert study["setting"] == "study" and study["pareto_max_porosity"] == "True"


def test_settings_finer_than_the_reference_are_named(tmp_path, monkeypatch, capsys):
    """The default reference (v3000-dx0.5) is coarser than the grid ladder's 0.4 and 0.3 um settings: a chart that
    includes them says that their errors are distances from a coarser answer (the docstring said the reference
    was the finest setting run)."""
    import argparse

    from plugins.study import reproduce as R
    monkeypatch.setattr(R, "run_cases", lambda *a, **k: [])          # nothing runs: the chart then stops, exit 3
    p = argparse.ArgumentParser()
    C.add_arguments(p)
    assert C.run(p.parse_args(["--settings", "v6000-dx0.3-dt2.7ns,v1000", "-o", str(tmp_path)])) == 3
    err = capsys.readouterr().err
    assert "v6000-dx0.3-dt2.7ns run on a finer grid than the reference v3000-dx0.5 (0.5 um)" in err
    assert "v1000" not in err.split("run on a finer grid")[0]
    assert C.run(p.parse_args(["--settings", "v1000", "-o", str(tmp_path)])) == 3
    assert "finer grid" not in capsys.readouterr().err
