"""The reproduction sweep: case scenes, caching by scene hash, the trend report and every output file."""
import os
from pathlib import Path

import numpy as np
import pytest

from core.cli import main
from plugins.study import reproduce as R


def test_case_scenes_follow_table_i_and_the_sweeps():
    base = R.case_scene("V2-L2-W2")
    assert base["protocol"]["target_velocity"] == 0.4 and "nucleus" in base["membrane_model"]
    l1 = R.case_scene("L1")
    assert l1["geometry"]["constriction_length"] == pytest.approx(0.15 * 64.8e-6)
    assert l1["membrane_model"]["cell"]["center"][0] == pytest.approx(20.3e-6)       # x0 of Table I
    assert l1["membrane_model"]["nucleus"]["center"][0] == pytest.approx(20.3e-6)
    simple = R.case_scene("simple")
    assert "nucleus" not in simple["membrane_model"] and "morse" not in simple["components"]["contact"]
    assert "morse" not in simple.get("contact", {})
    assert R.case_scene("V3")["protocol"]["target_velocity"] == 0.7
    assert R.case_scene("W1")["geometry"]["constriction_width"] == pytest.approx(3.6e-6)
    hashes = {R.scene_hash(R.case_scene(n)) for n in R.CASES}
    assert len(hashes) == len(R.CASES) == 9                              # 9 distinct runs
    assert R.scene_hash(base) != R.scene_hash(base, ["membrane_model.cell.vertices=500"])
    assert R.scene_hash(R.case_scene("V1", quick=True)) != R.scene_hash(R.case_scene("V1"))


TABLE_I = {"L1": (20.3e-6, 27.50e-6, 37.50e-6), "V2-L2-W2": (15.3e-6, 22.50e-6, 42.50e-6),
           "L3": (10.3e-6, 17.50e-6, 47.50e-6)}
"""Table I of the study: x0, x_s, x_e (m) for L1, L2, L3."""


@pytest.mark.parametrize("case", sorted(TABLE_I))
def test_the_length_cases_place_the_cell_and_the_slit_as_table_i(registry, case):
    """x0 as printed; x_s, x_e from Eq. 1 (L = 5.4 D = 64.8 um, L_sq = 0.15/0.30/0.45 L), which Table I's
    x_s, x_e (L_sq = 10/20/30 um) miss by at most 0.52 um (README, "Voxelised walls": the study's two
    sources disagree by 3 %; the channel follows Eq. 1)."""
    from core.scene import load_scene
    scene = load_scene(R.case_scene(case), registry)
    g = scene.configs["geometry"]
    x0, xs, xe = TABLE_I[case]
    assert scene.configs["membrane_model"].cell.center[0] == pytest.approx(x0, abs=1e-12)
    assert abs(g.constriction_start - xs) <= 0.33e-6 and abs(g.constriction_end - xe) <= 0.53e-6
    assert g.constriction_end - g.constriction_start == pytest.approx(
        {"L1": 0.15, "V2-L2-W2": 0.30, "L3": 0.45}[case] * 5.4 * 12e-6)


def test_trend_report_compares_loading_ratios():
    rows = [{"case": "V2-L2-W2", "status": "finished", "concentration_ratio_30s": 0.2},
            {"case": "V3", "status": "finished", "concentration_ratio_30s": 0.3},
            {"case": "simple", "status": "finished", "concentration_ratio_30s": 0.25},
            {"case": "W1", "status": "failed", "concentration_ratio_30s": np.nan},
            {"case": "W2-fine", "status": "finished", "concentration_ratio_30s": 0.2}]
    t = {x["trend"]: x for x in R.trend_report(rows)}
    v = t["loading rises with velocity (V2 -> V3)"]
    assert v["ours"] == pytest.approx(1.5) and v["study"] == 1.6 and v["verdict"] == "PASS"   # excess 0.5 / 0.6
    c = t["compound cell loads more than simple"]
    assert c["ours"] == pytest.approx(0.8) and c["verdict"] == "FAIL"
    assert t["narrower constriction loads more (W2 -> W1, at W1's grid)"]["verdict"] == "n/a"   # W1 failed
    assert not any("V1" in x["cases"] for x in t.values())                          # V1 not run


def _case(name, c, v=0.4, target=0.4):
    return {"case": name, "status": "finished", "concentration_ratio_30s": c, "average_velocity_m_s": v,
            "target_velocity_m_s": target}


def test_the_steps_the_study_calls_not_significant_must_be_the_smaller():
    """Sec. V B: "by increasing velocity from V_1 to V_2, the loaded drug does not increase significantly, while
    increasing velocity from V_2 to V_3 results in around 60% enhancement"; Sec. V C: "there is no distinct
    difference in loaded drug between constriction width of W_2 and W_3, while the drug concentration is doubled
    by changing from W_2 to W_1". The 1 um sweep's pattern (V2/V1 1.241 beside V3/V2 1.100) is the reverse of
    the study's, and was scored PASS as a sign."""
    def report(v1, v2, v3, w1, w2f, w3):
        rows = [_case("V1", v1, 0.2, 0.2), _case("V2-L2-W2", v2), _case("V3", v3, 0.7, 0.7), _case("W1", w1),
                _case("W2-fine", w2f), _case("W3", w3)]
        return {x["cases"]: x for x in R.trend_report(rows)}
    study_like = report(0.50, 0.51, 0.80, 1.0, 0.5, 0.49)
    assert study_like["V2-L2-W2 / V1"]["verdict"] == "PASS" and study_like["V2-L2-W2 / W3"]["verdict"] == "PASS"
    assert "not significant beside V3 / V2-L2-W2" == study_like["V2-L2-W2 / V1"]["study_says"]
    ours_1um = report(0.692, 0.692 * 1.241, 0.692 * 1.241 * 1.100, 0.5 * 1.149, 0.5, 0.692 * 1.241 / 1.157)
    assert ours_1um["V2-L2-W2 / V1"]["verdict"] == "FAIL" and ours_1um["V2-L2-W2 / W3"]["verdict"] == "FAIL"
    assert "+24.1%" in ours_1um["V2-L2-W2 / V1"]["reason"] and "+10.0%" in ours_1um["V2-L2-W2 / V1"]["reason"]
    assert R.verdict(0.98, None, 1.15)[0] == "PASS"       # a small fall beside a 15 % rise: not significant
    assert R.verdict(1.2, None, float("nan"))[0] == "n/a"  # the step it is judged against did not finish
    assert R.verdict(0.997, None, 0.725)[0] == "FAIL"     # beside a fall there is no contrast to hold
    t = {x["cases"]: x for x in R.trend_report([_case("V2-L2-W2", 0.5), _case("W3", 0.45)])}
    assert t["V2-L2-W2 / W3"]["verdict"] == "n/a" and "was not run" in t["V2-L2-W2 / W3"]["reason"]


def test_a_case_that_loads_nothing_is_not_a_case_that_did_not_finish():
    assert R.loading_ratio(0.3, 0.0) == float("inf") and np.isnan(R.loading_ratio(0.0, 0.0))
    assert R.verdict(float("inf"), None)[0] == "PASS" and R.verdict(float("inf"), 1.6)[0] == "FAIL"
    t = {x["cases"]: x for x in R.trend_report([_case("L3", 0.3), _case("V2-L2-W2", 0.0), _case("L1", 0.0)])}
    assert t["L3 / V2-L2-W2"]["verdict"] == "PASS" and "loads nothing" in t["L3 / V2-L2-W2"]["reason"]
    assert t["V2-L2-W2 / L1"] == t["V2-L2-W2 / L1"] | {"verdict": "n/a", "reason": "neither case loads any drug"}


def test_a_ratio_the_velocity_residual_could_reverse_is_undecided():
    """The 1 um sweep: the simple cell ran at 407 and the compound at 395 mm/s against 400 (README, the sweep's
    table), C/C_b of V1 0.692 at 201 and V3 0.944 at 681 mm/s: slope ln(0.944/0.692)/ln(681/201) = 0.2545,
    band 0.2545 x ln(407/395) = 0.0076. A verdict the band's two ends give alike stands: compound/simple
    (study 1.75) fails at 0.990, 0.995 and 1.005 alike. A sign-only one (L3/L2, the same velocities apart)
    within the band is UNDECIDED, outside it is decided."""
    base = [_case("V1", 0.692, 0.201, 0.2), _case("V3", 0.944, 0.681, 0.7), _case("simple", 0.867, 0.407)]
    for ratio in (0.990, 0.995, 1.005):
        t = {x["cases"]: x for x in R.trend_report(base + [_case("V2-L2-W2", 0.867 * ratio, 0.395)])}
        x = t["V2-L2-W2 / simple"]
        assert x["velocity_band"] == pytest.approx(0.2545 * np.log(407 / 395), rel=2e-3)
        assert x["verdict"] == "FAIL", x
    for ratio, expect in ((0.990, "FAIL"), (0.997, "UNDECIDED"), (1.005, "UNDECIDED"), (1.02, "PASS")):
        t = {x["cases"]: x for x in R.trend_report(base + [_case("V2-L2-W2", 0.8, 0.395),
                                                          _case("L3", 0.8 * ratio, 0.407)])}
        assert t["L3 / V2-L2-W2"]["verdict"] == expect, (ratio, t["L3 / V2-L2-W2"])


def test_every_case_states_its_fidelity_from_the_chart():
    """The chart row with the case's grid and vertex count (the study's 1 um, 2000 v for V2), none for the 0.6 um
    width cases, and the reference row for dx 0.5 um with 3000 vertices."""
    from core.scene import apply_overrides
    assert "the study's choice" in R.case_fidelity(R.case_scene("V2-L2-W2")) and "%" in R.case_fidelity(
        R.case_scene("V2-L2-W2"))
    assert "not charted" in R.case_fidelity(R.case_scene("W1"))
    fine = apply_overrides(R.case_scene("V3"), ["units.grid_spacing=5e-7", "membrane_model.cell.vertices=3000",
                                                "units.time_step=2.5e-9"])
    assert "reference" in R.case_fidelity(fine)
    assert "not charted" in R.case_fidelity(apply_overrides(fine, ["units.time_step=1e-8"]))    # another dt
    assert "not charted" in R.case_fidelity(R.case_scene("V3", base="study-literal"), "study-literal")
    # a --quick sweep is coarser than any chart row in more than the mesh (it was given the 1000-vertex row's
    # errors); --set changes beyond the charted paths are named beside the chart's figures
    quick = R.case_fidelity(R.case_scene("V2-L2-W2", quick=True), quick=True)
    assert quick.startswith("not charted (--quick:") and "protocol.velocity_tolerance = 0.06" in quick
    sets = ["membrane_model.cell.stretching=1.4e-3", "fluid.precision=f32"]
    told = R.case_fidelity(apply_overrides(R.case_scene("V2-L2-W2"), sets), overrides=sets)
    assert "%" in told and told.endswith("this run also changes membrane_model.cell.stretching, which the charts do not")


def test_a_case_on_the_grid_ladder_states_its_distance_from_the_finest_grid_run():
    """The grid-refinement chart (plugins/data/grid_chart.csv) answers for the 0.4 um setting, which the
    speed-accuracy chart does not have, with the porosity error its value columns give."""
    import csv

    from plugins.plugin import squeezelab_fidelity_charts
    with open(squeezelab_fidelity_charts()["study-grid"], newline="") as f:
        table = {r["setting"]: r for r in csv.DictReader(f)}
    ref = next(r for r in table.values() if r["reference"] == "True")
    p04 = float(table["v3000-dx0.4-dt4.8ns"]["max_porosity"])
    text = R.case_fidelity(R.case_scene("V1", setting="v3000-dx0.4-dt4.8ns"), setting="v3000-dx0.4-dt4.8ns")
    assert "finest grid run" in text and "speed-accuracy" not in text
    assert f"max porosity off by {abs(p04 - float(ref['max_porosity'])) / float(ref['max_porosity']):.1%}" in text
    both = R.case_fidelity(R.case_scene("V1", setting="v3000-dx0.5-dt7.5ns"), setting="v3000-dx0.5-dt7.5ns")
    assert "speed-accuracy chart's reference" in both and "finest grid run" in both
    assert "finest grid run" not in R.case_fidelity(R.case_scene("V2-L2-W2"))      # 1 um: not on the ladder


def test_a_trend_passes_only_with_the_studys_size_where_it_gives_one():
    """The sign, and where the study gives a ratio, our excess (ratio - 1) within a factor 1.5 of its excess."""
    assert R.verdict(1.08, 1.6)[0] == "FAIL" and "0.13 x" in R.verdict(1.08, 1.6)[1]
    assert R.verdict(1.41, 1.6)[0] == "PASS"                 # 0.68 x
    assert R.verdict(1.39, 1.6)[0] == "FAIL"                 # 0.65 x
    assert R.verdict(1.89, 1.6)[0] == "PASS" and R.verdict(1.91, 1.6)[0] == "FAIL"    # 1.48 x, 1.52 x
    assert R.verdict(1.01, None)[0] == "PASS"                # no number: the sign only
    assert R.verdict(0.99, None) == ("FAIL", "the sign is reversed")
    assert R.verdict(float("nan"), 1.6)[0] == "n/a"


def test_tiny_sweep_writes_every_file_and_resumes_from_the_cache(tmp_path, capsys):
    args = ["reproduce", "--quick", "--cases", "V2-L2-W2,simple", "-o", str(tmp_path),
            "--set", "protocol.target_velocity=0", "--set", "run.warmup.tolerance=1e-3"]
    code = main(args)
    out = capsys.readouterr()
    assert code == 0, out.err
    for name in ("summary.csv", "summary.md", "trends.md", "fig6_velocity.png", "fig10_width.png",
                 "fig12_length.png", "fig8_simple.png"):
        p = tmp_path / name
        assert p.is_file() and p.stat().st_size > 0, name
    assert (tmp_path / "fig8_simple.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "compound cell loads more than simple" in (tmp_path / "trends.md").read_text()
    rows = (tmp_path / "summary.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[1].startswith("V2-L2-W2,finished")
    assert len(list((tmp_path / "cases").glob("*.h5"))) == 2
    # a second call reuses both runs
    assert main(args) == 0
    err = capsys.readouterr().err
    assert err.count("cached") == 2 and "running" not in err


def test_bad_sweep_input_is_reported_before_anything_runs(tmp_path, capsys):
    assert main(["reproduce", "--cases", "V9", "-o", str(tmp_path)]) == 2
    assert "V9" in capsys.readouterr().err
    assert main(["reproduce", "--cases", "V1", "-o", str(tmp_path), "--set", "geometry.width=-1"]) == 2
    assert "geometry.width" in capsys.readouterr().err
    assert not (tmp_path / "cases").exists() or not list((tmp_path / "cases").iterdir())


def test_the_case_cache_key_changes_with_the_code(monkeypatch):
    """A finished case is reused only by the same code: the key covers the source of the five packages."""
    base = R.case_scene("V2-L2-W2")
    now = R.scene_hash(base)
    assert len(R.code_digest()) == 64 and R.scene_hash(base) == now          # stable within a process
    monkeypatch.setattr(R, "_CODE_DIGEST", "0" * 64)                         # as after an upgrade
    assert R.scene_hash(base) != now


def test_an_interrupted_sweep_stops_and_its_case_resumes(tmp_path, monkeypatch):
    """Ctrl-C in a case stops the whole sweep (the next case is not started); the same call again resumes the
    interrupted case from its checkpoint and runs the rest."""
    from core.runner import Runner
    scene = {"components": {"flow_solver": "lbm-d3q19", "geometry": "channel"},
             "run": {"steps": 3000, "warmup": {"enabled": False}}, "output": {"fields": False}}
    scenes = {"first": scene, "second": dict(scene, run={"steps": 2000, "warmup": {"enabled": False}})}

    def stop_at_1000(self, sim):
        if sim.step == 1000:
            raise KeyboardInterrupt

    monkeypatch.setattr(Runner, "on_step", stop_at_1000)
    with pytest.raises(KeyboardInterrupt):
        R.run_cases(tmp_path, scenes, log=lambda m: None)
    files = sorted(p.name.split("-")[0] for p in (tmp_path / "cases").glob("*.h5"))
    assert files == ["first"]                                             # the second was not started
    monkeypatch.undo()
    rows = R.run_cases(tmp_path, scenes, log=lambda m: None)
    assert [r["status"] for r in rows] == ["finished", "finished"]
    assert rows[0].get("resumed") is True and not rows[1].get("resumed")
    import h5py
    with h5py.File(next((tmp_path / "cases").glob("first-*.h5"))) as h5:
        assert int(h5.attrs["steps"]) == 3000


def test_a_defect_in_one_case_fails_that_case_and_the_sweep_goes_on(tmp_path, monkeypatch):
    """An unexpected exception in a case (W1 and W3 at 0.4 um once raised an AssertionError while the channel
    was built, and the sweep ended in a traceback without its summary) is that case's failure, named with the
    error and where it was raised; the other case finishes."""
    from core.runner import Runner
    scene = {"components": {"flow_solver": "lbm-d3q19", "geometry": "channel"},
             "run": {"steps": 100, "warmup": {"enabled": False}}, "output": {"fields": False}}
    real = Runner.__init__

    def broken(self, scene, *args, **kw):
        if scene.raw.get("geometry", {}).get("constriction_width") == 3.6e-6:
            raise AssertionError
        real(self, scene, *args, **kw)
    monkeypatch.setattr(Runner, "__init__", broken)
    narrow = dict(scene, geometry={"constriction_width": 3.6e-6})
    rows = R.run_cases(tmp_path, {"narrow": narrow, "wide": scene}, log=lambda m: None)
    assert rows[0]["status"] == "failed" and "internal error: AssertionError" in rows[0]["failure"]
    assert rows[1]["status"] == "finished"
    csv_path, md_path = R.write_tables(rows, tmp_path)
    assert "narrow" in md_path.read_text()
    monkeypatch.undo()                       # a scene this grid cannot build: its own message, not a defect
    rows = R.run_cases(tmp_path, {"open": dict(scene, geometry={"constriction_width": 14.6e-6})}, log=lambda m: None)
    assert rows[0]["status"] == "failed" and "blocks no grid node" in rows[0]["failure"]
    assert "internal error" not in rows[0]["failure"]


def test_sigterm_to_a_sweep_stops_its_worker_processes(tmp_path):
    """`kill` (SIGTERM) of `reproduce --jobs 2` reaches its workers: the sweep exits as on Ctrl-C (130) and no
    worker outlives it (before, the two workers ran their cases on as orphans)."""
    import signal
    import subprocess
    import sys
    import time
    cmd = [sys.executable, "-m", "core.cli", "reproduce", "--quick", "--jobs", "2", "--cases", "V2-L2-W2,simple",
           "-o", str(tmp_path), "--set", "protocol.target_velocity=0", "--set", "run.warmup.tolerance=1e-9"]
    parent = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, cwd=Path(R.__file__).resolve().parents[2])
    t0 = time.time()
    while len(list((tmp_path / "cases").glob("*.h5"))) < 2:      # both cases started (their runners built)
        assert parent.poll() is None and time.time() - t0 < 300, parent.communicate()[1]
        time.sleep(0.2)
    time.sleep(2.0)
    workers = [int(d) for d in os.listdir("/proc") if d.isdigit() and _parent_of(int(d)) == parent.pid]
    assert len(workers) >= 2
    parent.send_signal(signal.SIGTERM)
    err = parent.communicate(timeout=180)[1]
    assert parent.returncode == 130, err
    assert "interrupted" in err
    deadline = time.time() + 10
    while any(_parent_of(w) is not None for w in workers) and time.time() < deadline:
        time.sleep(0.2)
    assert not [w for w in workers if _parent_of(w) is not None], err


def _parent_of(pid: int):
    """The parent's pid of a live process (Linux /proc), None once it is gone or a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return None if fields[0] == "Z" else int(fields[1])


def test_each_case_reports_its_progress(tmp_path, capsys):
    """A sweep's case is no longer silent: its stages are logged with the case's name in front."""
    scene = {"components": {"flow_solver": "lbm-d3q19", "geometry": "channel"},
             "run": {"steps": 300, "warmup": {"enabled": False}}, "output": {"fields": False}}
    rows = R.run_cases(tmp_path, {"one": scene}, log=lambda m: None)
    assert rows[0]["status"] == "finished"
    err = capsys.readouterr().err
    assert "[one run] 300 steps in" in err


def test_the_study_literal_bundle_takes_table_ii_eq19_and_eq26_literally():
    """Table II: k_v = 900 N/m^2 (cell and nucleus), k_al = 2e-5 N/m; Eq. 19's zeta (scale 1) with linear
    interpolation; Eq. 26: a = 0.0005 [F][L]^2.2 with [L] = 1 um, [t] = 1 us (0.01 [t] = 1e-8 s, Eq. 2),
    [M] = rho [L]^3, so [F] = [M][L]/[t]^2 = 1e-9 N; cut-off 0.1 [L]. Its checks report, and the guard too."""
    lit = R.case_scene("V2-L2-W2", base="study-literal")
    mm = lit["membrane_model"]
    assert mm["cell"]["volume"] == mm["nucleus"]["volume"] == 900.0 and mm["cell"]["local_area"] == 2e-5
    assert lit["fluid_coupling"]["stencil"] == "trilinear" and lit["fluid_coupling"]["scale"] == 1.0
    L, t, rho = 1e-6, 1e-6, 1000.0
    F = rho * L ** 3 * L / t ** 2
    wall = lit["contact"]["soft-sphere-wall"]
    assert wall["strength"] == pytest.approx(0.0005 * F * L ** 2.2, rel=2e-3) and wall["cutoff"] == pytest.approx(0.1 * L)
    assert mm["on_lost_physics"] == "report" and lit["run"]["stability_guard"] == "report"
    base = R.case_scene("V2-L2-W2")                              # everything else is the validated scene
    for key in ("geometry", "protocol", "units", "fluid"):
        assert lit[key] == base[key]
    assert R.case_scene("simple", base="study-literal")["membrane_model"].get("nucleus") is None


def test_worker_processes_run_several_cases_each(tmp_path, capsys, monkeypatch):
    """--jobs 2 with three cases: a worker process runs a second case after its first, with the thread
    governor and the pool-sized split (core.threads) in each worker. The workers inherit no NUMBA_NUM_THREADS,
    as from a plain shell. (A full sweep crashed this way in a worker's second case before partitions() was
    read once from the launched pool; this reduced sweep did not reproduce that crash.)"""
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    args = ["reproduce", "--quick", "--jobs", "2", "--cases", "V2-L2-W2,simple,V3", "-o", str(tmp_path),
            "--set", "protocol.target_velocity=0", "--set", "run.warmup.tolerance=1e-3"]
    code = main(args)
    assert code == 0, capsys.readouterr().err
    rows = (tmp_path / "summary.csv").read_text().splitlines()
    assert len(rows) == 4 and all(",finished," in r for r in rows[1:])


def test_a_chart_setting_applies_to_every_case_and_a_repeated_scene_runs_once(tmp_path):
    """--setting v3000-dx0.5 puts every case on the 0.5 um grid, W1 and W2-fine included (so W2-fine is the
    V2-L2-W2 scene and one hash), starts targeting from the forces measured there, and labels a case with its
    own grid only where it differs from the sweep's; two cases of one scene run once, filed under both names."""
    fine = {n: R.case_scene(n, setting="v3000-dx0.5") for n in R.CASES}
    for n, scene in fine.items():
        assert scene["units"]["grid_spacing"] == 5e-7 and scene["units"]["time_step"] == 2.5e-9, n
        assert scene["membrane_model"]["cell"]["vertices"] == 3000, n
    assert fine["V1"]["fluid"]["driving"]["body_force"][0] == R.FIRST_GUESSES["v3000-dx0.5"]["V1"]
    assert R.case_scene("V1")["fluid"]["driving"]["body_force"][0] == 0.6e8      # the study's setting: its own
    assert fine["W1"]["geometry"]["constriction_width"] == pytest.approx(3.6e-6)
    assert R.scene_hash(fine["W2-fine"]) == R.scene_hash(fine["V2-L2-W2"])
    assert len({R.scene_hash(s) for s in fine.values()}) == 8
    assert R.case_label("W1", R.case_scene("W1")) == "W1 = 0.3 D (dx 0.6 um)"
    assert R.case_label("W1", fine["W1"]) == "W1 = 0.3 D"
    scene = {"components": {"flow_solver": "lbm-d3q19", "geometry": "channel"},
             "run": {"steps": 200, "warmup": {"enabled": False}}, "output": {"fields": False}}
    log = []
    import h5py
    stale = tmp_path / "cases" / f"two-{R.scene_hash(scene)}.h5"       # a failed earlier try of the same scene
    stale.parent.mkdir(parents=True)
    with h5py.File(stale, "w") as h5:
        h5.attrs["status"] = "failed"
    rows = R.run_cases(tmp_path, {"one": scene, "two": dict(scene)}, log=log.append)
    assert [r["status"] for r in rows] == ["finished", "finished"]
    assert rows[1]["same_as"] == "one" and rows[1]["wall_time_s"] == 0.0
    assert len(list((tmp_path / "cases").glob("*.h5"))) == 2
    import os
    assert os.path.samefile(stale, next((tmp_path / "cases").glob("one-*.h5")))
    assert any("[two] the same scene as one" in m for m in log)
    again = R.run_cases(tmp_path, {"one": scene, "two": dict(scene)}, log=log.append)
    assert [r["cached"] for r in again] == [True, True]
    # the other way round: only the later case's file is there; the earlier is filed from it, nothing runs
    one = next((tmp_path / "cases").glob("one-*.h5"))
    two = next((tmp_path / "cases").glob("two-*.h5"))
    one.unlink()
    log.clear()
    back = R.run_cases(tmp_path, {"one": scene, "two": dict(scene)}, log=log.append)
    assert back[0]["same_as"] == "two" and back[0]["wall_time_s"] == 0.0 and back[1]["cached"]
    assert os.path.samefile(one, two)
    assert any("[one] the same scene as two" in m for m in log)
    assert not any(m.startswith("[one]") and "mm/s" in m for m in log)          # no run's row for it


def test_quick_keeps_a_settings_mesh_and_each_bundle_starts_from_its_own_first_guesses():
    """--quick coarsens the study's cell, but the mesh a --setting names is what was asked for; the first
    guesses of the body force belong to the bundle they were measured on: study-literal has its own, or none."""
    assert R.case_scene("V1", quick=True)["membrane_model"]["cell"]["vertices"] == R.QUICK["membrane_model.cell.vertices"]
    quick_fine = R.case_scene("V1", quick=True, setting="v3000-dx0.5")
    assert quick_fine["membrane_model"]["cell"]["vertices"] == 3000
    assert quick_fine["protocol"]["velocity_tolerance"] == R.QUICK["protocol.velocity_tolerance"]
    guess = R.FIRST_GUESSES["v3000-dx0.5"]["V1"]
    assert R.case_scene("V1", base="validated", setting="v3000-dx0.5")["fluid"]["driving"]["body_force"][0] == guess
    assert R.case_scene("V1", base=R.SCENE, setting="v3000-dx0.5")["fluid"]["driving"]["body_force"][0] == guess
    literal = R.case_scene("V1", base="study-literal", setting="v3000-dx0.5")
    assert literal["fluid"]["driving"]["body_force"][0] == R.case_scene("V1", base="study-literal")["fluid"][
        "driving"]["body_force"][0] != guess
    # where the literal bundle's own sweep at a setting converged, it starts from those forces, not the validated
    own = {n: R.case_scene(n, base="study-literal", setting="v3000-dx0.4-dt9.6ns") for n in R.CASES}
    for n, scene in own.items():
        want = R.LITERAL_FIRST_GUESSES["v3000-dx0.4-dt9.6ns"][n]
        assert scene["fluid"]["driving"]["body_force"][0] == want != R.FIRST_GUESSES["v3000-dx0.4-dt9.6ns"][n], n
    assert R.scene_hash(own["W2-fine"]) == R.scene_hash(own["V2-L2-W2"])


def test_an_unknown_setting_is_refused_before_anything_runs(tmp_path, capsys):
    assert main(["reproduce", "--setting", "dx0.1", "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--setting" in err and "v3000-dx0.5" in err


def test_a_setting_beyond_the_grid_and_mesh_is_referred_to_its_chart_row():
    """case_fidelity matches only the grid and the mesh: a setting that changes the precision or the coupling
    must not be reported with the study setting's errors."""
    scene = R.case_scene("V2-L2-W2", setting="peskin")
    assert "the study's choice" in R.case_fidelity(scene)                 # what the grid and mesh alone match
    text = R.case_fidelity(scene, setting="peskin")
    assert "'peskin'" in text and "components.fluid_coupling" in text
    assert text.startswith("not charted") and "no shipped chart has its row" in text    # the chart has no such row
    # a setting's row holds for its own grid only, and a --set it does not chart is named
    from core.scene import apply_overrides
    finer = apply_overrides(R.case_scene("V2-L2-W2", setting="bgk"), ["units.grid_spacing=5e-7"])
    assert R.case_fidelity(finer, setting="bgk", overrides=["units.grid_spacing=5e-7"]).startswith(
        "not charted (setting 'bgk' with units.grid_spacing set apart from its chart row)")
    assert R.case_fidelity(R.case_scene("W1", setting="bgk"), setting="bgk").startswith(
        "not charted (setting 'bgk' with units.grid_spacing")                 # W1 runs at 0.6 um: not the 1 um row
    undone = apply_overrides(R.case_scene("V2-L2-W2", setting="bgk"), ['components.collision="trt"'])
    assert "components.collision" in R.case_fidelity(undone, setting="bgk",
                                                     overrides=['components.collision="trt"']).split("set apart")[0]
    told = R.case_fidelity(R.case_scene("V2-L2-W2", setting="bgk"), setting="bgk", overrides=["fluid.density=1000"])
    assert "the chart's row of that setting" in told and told.endswith("this run also changes fluid.density, which the "
                                                                       "charts do not")
    assert "reference" in R.case_fidelity(R.case_scene("V3", setting="v3000-dx0.5"), setting="v3000-dx0.5")


def test_a_summary_row_gives_the_velocity_the_target_was_for_and_a_resumed_case_its_whole_time(tmp_path,
                                                                                               monkeypatch):
    """The summary's V avg is in the reading the target was for (protocol.velocity_reading: with 'passage' it
    gave the transit reading, 0.457 against a target of 0.4 met at 0.401); a resumed case's wall time adds the
    stepping time up to its checkpoint (it was the resumed part's alone, which made an interrupted chart setting
    look cheap)."""
    import types

    import h5py
    from core.runner import Runner
    out = tmp_path / "case.h5"
    with h5py.File(out, "w") as h5:
        h5.attrs.update({"status": "finished", "target_velocity": 0.4, "average_cell_velocity": 0.457,
                         "passage_average_cell_velocity": 0.401, "velocity_reading": "passage"})
    assert R.summarize("V2", out)["average_velocity_m_s"] == pytest.approx(0.401)
    with h5py.File(out, "r+") as h5:
        h5.attrs["velocity_reading"] = "transit"
    assert R.summarize("V2", out)["average_velocity_m_s"] == pytest.approx(0.457)
    resumed = types.SimpleNamespace(sim=types.SimpleNamespace(wall_time=100.0), execute=lambda: 0,
                                    quiet=True, case="", progress_interval=0.0)
    monkeypatch.setattr(Runner, "resume", staticmethod(lambda *a, **k: resumed))
    monkeypatch.setattr(R, "_resumable", lambda path: True)
    row = R._run_case("V2", {}, str(out))
    assert row["resumed"] and row["wall_time_s"] >= 100.0
    with h5py.File(out) as h5:
        assert h5.attrs["run_wall_time"] >= 100.0


def test_case_files_prefer_a_finished_file_to_a_newer_failed_one(tmp_path):
    """The scripts that read a finished sweep (docs/plot_trend_mechanism.py) take case_files' file: a newer
    failed or running version of a case must not hide its finished one (it did: the newest of any status)."""
    import time

    import h5py
    cases = tmp_path / "cases"
    cases.mkdir()
    for stem, status in (("V2-aaaaaaaaaaaa", "finished"), ("V2-bbbbbbbbbbbb", "failed"),
                         ("V1-cccccccccccc", "failed")):
        with h5py.File(cases / f"{stem}.h5", "w") as h5:
            h5.attrs["status"] = status
        time.sleep(0.02)                                    # distinct modification times, in this order
    files = R.case_files(tmp_path)
    assert files["V2"].name == "V2-aaaaaaaaaaaa.h5"
    assert files["V1"].name == "V1-cccccccccccc.h5"          # no finished one: the newest, whatever its status


def test_the_loading_columns_header_gives_the_loadings_duration(tmp_path):
    """summary.md's C/Cb column is at the loading's end: 30 s by default, else loading_model.duration (the header
    said 30 s whatever the duration)."""
    def header(*durations):
        rows = [{"case": f"c{i}", "status": "finished", "loading_duration_s": d} for i, d in enumerate(durations)]
        _, md = R.write_tables(rows, tmp_path)
        return md.read_text().splitlines()[0]
    assert "C/Cb (30 s)" in header(30.0, 30.0)
    assert "C/Cb (10 s)" in header(10.0) and "30 s" not in header(10.0)
    assert "C/Cb (end of loading; see loading_duration_s)" in header(10.0, 30.0)


def test_the_summary_lists_the_stability_checks_warnings(tmp_path):
    """A case run with a warning-level limit failing says so in summary.md beside the failures a literal bundle
    runs through (it listed only those)."""
    rows = [{"case": "V1", "status": "finished", "guard_warnings": "fluid_coupling.scale: the slit mode"},
            {"case": "V3", "status": "finished"}]
    _, md = R.write_tables(rows, tmp_path)
    text = md.read_text()
    assert "* V1: stability check warned: fluid_coupling.scale: the slit mode" in text and "* V3" not in text
