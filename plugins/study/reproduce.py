"""``squeezelab reproduce``: the study's sweep (Sec. V B-D), its figures, summary table and trend report.

Cases, all built from ``scenes/study_squeeze.toml`` (the V2/L2/W2 compound cell):

* velocities V1/V2/V3 = 200/400/700 mm/s at L2, W2 (Fig. 6 of the study);
* constriction widths W1/W2/W3 = 0.3/0.4/0.5 D at V2, L2 (Fig. 10);
* constriction lengths L1/L2/L3 = 0.15/0.30/0.45 L at V2, W2, with x0 from Table I (Fig. 12);
* the simple cell (no nucleus, no Morse contact) at V2/L2/W2 (Fig. 8).

V2/L2/W2 is shared by the three sweeps. W1 = 3.6 um is only 3.6 grid nodes at 1 um (voxelised to 4), so
W1 runs at dx = 0.6 um (6 nodes) beside a W2 run at that grid (8 nodes): 9 distinct runs. Each case's scene is hashed
(SHA-256 of its canonical JSON); its output ``DIR/cases/<case>-<hash>.h5`` is reused when it exists and
finished, so an interrupted sweep resumes where it stopped and a changed scene is rerun. Cases run in
local processes (``--jobs``) or on a Dask cluster (``--scheduler``).
"""
from __future__ import annotations

import copy
import csv
import hashlib
import json
import math
import os
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from core import console
from core.runner import INTERRUPTED_EXIT_CODES as INTERRUPTED  # a stopped run stops the sweep
from core.scene import set_path
from plugins import SCENE_DIR

SCENE = SCENE_DIR / "study_squeeze.toml"
BUNDLES = {"validated": SCENE, "study-literal": SCENE_DIR / "study_literal.toml"}
"""The scene every case is built from, by ``--bundle`` name: the validated default (the study's configuration
with its measured departures, scenes/study_squeeze.toml) or Table II, Eq. 19 and Eq. 26 taken literally."""
D = 12e-6
L = 64.8e-6
# (name, sweep groups, scene changes); None in a value removes the key
CASES = {
    "V2-L2-W2": {"groups": ("velocity", "width", "length", "cell"), "label": "V2 L2 W2 (compound)",
                 "set": {}},
    "V1": {"groups": ("velocity",), "label": "V1 = 200 mm/s",
           "set": {"protocol.target_velocity": 0.2, "fluid.driving.body_force": [0.6e8, 0.0, 0.0]}},
    "V3": {"groups": ("velocity",), "label": "V3 = 700 mm/s",
           "set": {"protocol.target_velocity": 0.7, "fluid.driving.body_force": [2.1e8, 0.0, 0.0]}},
    # W1 = 3.6 um is 3.6 nodes at 1 um (voxelised to 3 um it jammed the cell at the entrance): the width
    # sweep's narrow end runs at dx = 0.6 um (W1 = 6 nodes exactly, in a 26-node channel of the same parity;
    # tau 0.6), beside W2 at the same grid (8 nodes)
    # W1's and W3's first-guess forces: what the sweep on exact slits converged to (22 December 2026, README "The
    # width sweep on exact slits"; before, 1.6e8 and 1.0e8 for the 12-17 % wider slits: W1 took three passages)
    "W1": {"groups": ("width",), "label": "W1 = 0.3 D",
           "set": {"geometry.constriction_width": 0.3 * D, "fluid.driving.body_force": [2.29e8, 0.0, 0.0],
                   "units.grid_spacing": 6e-7, "units.time_step": 1.2e-8}},
    "W2-fine": {"groups": ("width",), "label": "W2 = 0.4 D",
                "set": {"units.grid_spacing": 6e-7, "units.time_step": 1.2e-8}},   # V2's force: V2's scene on a grid
    "W3": {"groups": ("width",), "label": "W3 = 0.5 D",
           "set": {"geometry.constriction_width": 0.5 * D, "fluid.driving.body_force": [8.61e7, 0.0, 0.0]}},
    "L1": {"groups": ("length",), "label": "L1 = 0.15 L",
           "set": {"geometry.constriction_length": 0.15 * L, "cell_x0": 20.3e-6}},
    "L3": {"groups": ("length",), "label": "L3 = 0.45 L",
           "set": {"geometry.constriction_length": 0.45 * L, "cell_x0": 10.3e-6,
                   "fluid.driving.body_force": [1.4e8, 0.0, 0.0]}},
    "simple": {"groups": ("cell",), "label": "simple cell (no nucleus)",
               "set": {"membrane_model.nucleus": None, "components.contact": ["soft-sphere-wall"],
                       "contact.morse": None}},
}
SWEEPS = {  # figure of the study, the cases in order, the label of each
    "velocity": ("fig6_velocity", ("V1", "V2-L2-W2", "V3"), "V1 / V2 / V3 at L2, W2 (Fig. 6)"),
    "width": ("fig10_width", ("W1", "W2-fine", "V2-L2-W2", "W3"), "W1 / W2 / W3 at V2, L2 (Fig. 10)"),
    "length": ("fig12_length", ("L1", "V2-L2-W2", "L3"), "L1 / L2 / L3 at V2, W2 (Fig. 12)"),
    "cell": ("fig8_simple", ("simple", "V2-L2-W2"), "simple vs compound cell at V2, L2, W2 (Fig. 8)"),
}
# the study's conclusions: (title, numerator case, denominator case, the study's ratio or None, rule). The rule
# RISES: the ratio exceeds 1 (and, where the study gives a ratio, its excess is the study's within EXCESS_FACTOR).
# (SMALLER_STEP, a, b): the study calls this step not significant beside the step a / b it contrasts it with
# (Sec. V B: "by increasing velocity from V_1 to V_2, the loaded drug does not increase significantly, while
# increasing velocity from V_2 to V_3 results in around 60% enhancement"; Sec. V C: "there is no distinct
# difference in loaded drug between constriction width of W_2 and W_3, while the drug concentration is doubled
# by changing from W_2 to W_1"): our |ratio - 1| must be below our |a / b - 1|. The study gives no number for
# "not significant"; the contrast it draws is the one thing it states, so that is what is judged.
RISES = "ratio > 1"
SMALLER_STEP = "a smaller step than"
TRENDS = (
    ("loading rises with velocity (V2 -> V3)", "V3", "V2-L2-W2", 1.6, RISES),
    ("loading hardly rises from V1 to V2 (a smaller step than V2 -> V3)", "V2-L2-W2", "V1", None,
     (SMALLER_STEP, "V3", "V2-L2-W2")),
    ("narrower constriction loads more (W2 -> W1, at W1's grid)", "W1", "W2-fine", 2.0, RISES),
    ("no distinct difference from W3 to W2 (a smaller step than W2 -> W1)", "V2-L2-W2", "W3", None,
     (SMALLER_STEP, "W1", "W2-fine")),
    ("longer constriction loads more (L2 -> L3)", "L3", "V2-L2-W2", None, RISES),
    ("longer constriction loads more (L1 -> L2)", "V2-L2-W2", "L1", None, RISES),
    ("compound cell loads more than simple", "V2-L2-W2", "simple", 1.75, RISES),
)
FIRST_GUESSES = {
    # setting (plugins/study/chart.py SETTINGS) -> case -> the body force (N/m^3) velocity targeting starts
    # from. These are the forces the targeting converged to in the sweep at that setting (17 December 2026,
    # docs: README "The sweep at 0.5 um with 3000 vertices"); a guess only saves passages: the velocity is
    # still measured and the force iterated until it is within protocol.velocity_tolerance.
    "v3000-dx0.5": {"V2-L2-W2": 1.2e8, "W2-fine": 1.2e8, "V1": 62905263.157894745, "V3": 2.1e8,
                    "W1": 188294736.8421053, "W3": 87789473.68421051, "L1": 102240000.00000003,
                    "L3": 146758620.68965518, "simple": 113936842.10526316},
}
# (W1's force there is for the 4.0 um slit the 0.5 um grid gave W1 before the channel took the slit's node
# parity; on today's 3.5 um slit W1 tears at that grid: README "Grid convergence")
# the same grid at 3 x the time step: V2's velocity at 1.2e8 N/m^3 is 0.4018 against 0.4017 m/s, so the
# same forces; every case of that sweep met its target at them in one passage (22 December 2026, README
# "The 0.5 um sweep at 3 x the time step")
FIRST_GUESSES["v3000-dx0.5-dt7.5ns"] = dict(FIRST_GUESSES["v3000-dx0.5"])
# the forces the 0.4 um sweep converged to (22 December 2026, README "Grid convergence"; centred channel, exact
# slits: W1 3.6 um and W3 6.0 um, where the 0.5 um sweep's W1 had 4.0 um)
FIRST_GUESSES["v3000-dx0.4-dt4.8ns"] = {"V2-L2-W2": 1.277e8, "W2-fine": 1.277e8, "V1": 66941684.210526325,
                                       "V3": 223475000.0, "W1": 237256677.42217442, "W3": 87567569.69815071,
                                       "L1": 108800400.00000003, "L3": 156175632.18390808,
                                       "simple": 121247789.47368422}
# the same grid at 2 x the time step: V2 at 1.277e8 N/m^3 gives 0.4005 against 0.4006 m/s (23 December 2026)
FIRST_GUESSES["v3000-dx0.4-dt9.6ns"] = dict(FIRST_GUESSES["v3000-dx0.4-dt4.8ns"])
# the study-literal bundle's own forces (its friction and moduli differ), where its sweep at a setting has
# converged: at 0.4 um, 9.6 ns the forces of 23 December 2026 (README "The study-literal bundle at 0.4 um";
# from its 1 um forces every case needed two or three passages)
LITERAL_FIRST_GUESSES = {
    "v3000-dx0.4-dt9.6ns": {"V2-L2-W2": 1.459e8, "W2-fine": 1.459e8, "V1": 7.647e7, "V3": 2.436e8, "W1": 2.619e8,
                            "W3": 9.695e7, "L1": 1.12e8, "L3": 1.753e8, "simple": 1.455e8},
}
FIRST_GUESSES_OF = {"validated": FIRST_GUESSES, "study-literal": LITERAL_FIRST_GUESSES}
"""Each bundle's first guesses (BUNDLES' names), measured on its own mechanics."""
# at 0.3 um with 6000 vertices V2 met it (0.3987 m/s) at 1.364e8 N/m^3 after a first passage at 1.29e8
FIRST_GUESSES["v6000-dx0.3-dt2.7ns"] = {k: v * 1.364e8 / 1.2e8 for k, v in FIRST_GUESSES["v3000-dx0.5"].items()}
QUICK = {"membrane_model.cell.vertices": 1000, "run.warmup.tolerance": 1e-4, "protocol.velocity_tolerance": 0.06,
         "output.mesh_interval": 0.0}


# ------------------------------------------------------------------------------------------------ scenes
def case_scene(name: str, quick: bool = False, base: Path | str = SCENE, setting: str | None = None) -> dict:
    """The scene dict of one case (the study scene with the case's changes; coarser with ``quick``). ``base``:
    a scene file or a bundle name (BUNDLES). ``setting``: a setting of the speed-accuracy chart
    (plugins/study/chart.py SETTINGS) applied to every case after the case's own changes (so its grid
    replaces W1's and W2-fine's 0.6 um), with the first guess of the body force measured at that setting
    (FIRST_GUESSES) where there is one."""
    scene = tomllib.loads(Path(BUNDLES.get(base, base)).read_text())
    changes = dict(CASES[name]["set"])
    fixed = {}
    if setting:
        from plugins.study.chart import SETTINGS
        fixed = SETTINGS[setting][1]
        changes.update(fixed)
        # each bundle's guesses were measured on its own mechanics (study-literal's friction and moduli need
        # other forces); a bundle or setting without them starts from the case's own
        guess = FIRST_GUESSES_OF.get(_bundle_name(base), {}).get(setting, {}).get(name)
        if guess is not None:
            changes["fluid.driving.body_force"] = [guess, 0.0, 0.0]
    x0 = changes.pop("cell_x0", None)
    for path, value in changes.items():
        set_path(scene, path, copy.deepcopy(value))
    mm = scene["membrane_model"]
    if x0 is not None:
        for m in ("cell", "nucleus"):
            if m in mm:
                mm[m]["center"] = [x0] + list(mm[m]["center"][1:])
    scene.setdefault("components", {})
    scene["components"]["pore_model"] = scene["components"].get("pore_model", "md-cgmd")
    scene["components"]["loading_model"] = scene["components"].get("loading_model", "max-porosity")
    scene.setdefault("output", {})["fields"] = False
    if quick:
        for path, value in QUICK.items():
            if path not in fixed:        # a setting's own mesh (and grid) is what was asked for: kept
                set_path(scene, path, value)
    return scene


def _bundle_name(base) -> str | None:
    """The BUNDLES name of a scene given by name or by file, None for another scene file."""
    if isinstance(base, str) and base in BUNDLES:
        return base
    return next((k for k, f in BUNDLES.items() if Path(base).resolve() == f.resolve()), None)


def case_label(name: str, scene: dict) -> str:
    """The case's label, with its grid spacing where the case's own grid is in effect (W1 and W2-fine run at
    0.6 um unless a setting or --set puts every case on one grid, which then replaces it)."""
    label = CASES[name]["label"] if name in CASES else name
    dx = scene.get("units", {}).get("grid_spacing")
    ref = CASES.get(name, {}).get("set", {}).get("units.grid_spacing")
    if ref is not None and dx is not None and math.isclose(dx, ref, rel_tol=1e-9):
        label += f" (dx {dx * 1e6:g} um)"
    return label


def code_digest() -> str:
    """SHA-256 of squeezelab's own source (every .py file of its five packages and the shipped data) and
    the installed third-party providers of components: what besides the scene decides a result, the
    defaults included (they live in the code). Computed once per process."""
    global _CODE_DIGEST
    if _CODE_DIGEST is None:
        root = Path(__file__).resolve().parents[2]
        h = hashlib.sha256()
        for pkg in ("core", "flowsolvers", "membranes", "plugins", "damage_models"):
            for f in sorted((root / pkg).rglob("*")):
                if f.is_file() and f.suffix in (".py", ".csv"):
                    h.update(str(f.relative_to(root)).encode())
                    h.update(f.read_bytes())
        from core.registry import default_registry
        providers = sorted({s.provider for s in default_registry().all()})
        h.update(json.dumps(providers).encode())
        _CODE_DIGEST = h.hexdigest()
    return _CODE_DIGEST


_CODE_DIGEST = None


def scene_hash(scene: dict, overrides=()) -> str:
    """SHA-256 (first 12 hex digits) of the scene, the overrides applied to it and the code that runs it
    (``code_digest``): a finished case is reused only by the same code."""
    text = json.dumps({"scene": scene, "set": list(overrides), "code": code_digest()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def case_files(out_dir) -> dict:
    """case name -> its file in ``out_dir/cases``; where the folder holds several versions of a case (other
    scenes or code), the newest finished one, or the newest of any status where none finished (a newer failed
    or running file no longer hides a finished result). For the scripts that read a finished sweep."""
    import re
    files = sorted((Path(out_dir) / "cases").glob("*.h5"), key=lambda f: (_finished(f), f.stat().st_mtime))
    return {re.sub(r"-[0-9a-f]{12,}$", "", f.stem): f for f in files}


def case_path(out_dir, name: str, quick: bool = False, overrides=(), bundle: str = "validated",
              setting: str | None = None) -> Path:
    return Path(out_dir) / "cases" / f"{name}-{scene_hash(case_scene(name, quick, bundle, setting), overrides)}.h5"


# ------------------------------------------------------------------------------------------------- runs
def run_case(name: str, scene: dict, out: str, overrides=()) -> dict:
    """Run one case to ``out`` (in this process; ``overrides`` as ``--set``); returns its summary row. A scene
    the case cannot build (a SceneError raised while its components are built, e.g. a constriction that blocks
    no grid node on this grid) and an unexpected error (a defect) are its row's failure, with the message
    (and, for a defect, where it was raised), so the other cases and the summary go on."""
    from core.errors import SceneError
    try:
        return _run_case(name, scene, out, overrides)
    except SceneError as e:
        console.info(f"[{name}] failed: {e}")
        return _unrun_row(name, "failed", str(e), 2)
    except Exception as e:          # not KeyboardInterrupt: Ctrl-C still stops the sweep
        import traceback
        where = traceback.extract_tb(e.__traceback__)[-1]
        text = f"{type(e).__name__}{': ' + str(e) if str(e) else ''}"
        console.info(f"[{name}] failed with an internal error: {text} ({where.filename}:{where.lineno})")
        return _unrun_row(name, "failed", f"internal error: {text} at {Path(where.filename).name}:{where.lineno} "
                                          "(a defect; please report it with the case's scene)", 1)


def _unrun_row(name: str, status: str, failure: str, exit_code: int) -> dict:
    """The summary row of a case with no numbers (refused by the guard, or failed before its run ended)."""
    return {"case": name, "label": CASES[name]["label"] if name in CASES else name, "status": status,
            "failure": failure, "wall_time_s": float("nan"), "exit_code": exit_code,
            **{k: float("nan") for k in _NUMBERS}}


def _run_case(name: str, scene: dict, out: str, overrides=()) -> dict:
    from core.registry import default_registry
    from core.runner import Runner
    from core.scene import load_scene
    from core.stability import guard, in_one_line
    reg = default_registry()
    t0 = time.perf_counter()
    if _resumable(out):     # an interrupted (or killed) case goes on from its checkpoint
        runner = _with_progress(Runner.resume(out, reg, quiet=True), name)
        earlier = runner.sim.wall_time                # the stepping time up to the checkpoint, restored from it
        t0 = time.perf_counter()
        code = runner.execute()
        # the whole case's: the resumed part and the earlier one up to its checkpoint (only the resumed part
        # before, which made an interrupted chart setting look cheap; the earlier part's set-up is not known)
        wall = earlier + time.perf_counter() - t0
        if code == 0:
            _set_attr(out, "run_wall_time", wall)
        return summarize(name, out) | {"wall_time_s": wall, "exit_code": code, "resumed": True}
    runner = Runner(load_scene(scene, reg, list(overrides)), reg, out, quiet=True)
    refused, reported, warned = guard(runner.sim)   # a literal bundle's failed limits are only reported
    guard_note, guard_warnings = in_one_line(reported), in_one_line(warned)
    if guard_warnings:
        print(f"[{name}] warning: the stability check warns: {guard_warnings}", file=sys.stderr)
    _with_progress(runner, name)
    if refused:         # the pre-run guard of `squeezelab run`: an unstable setting is not run
        return _unrun_row(name, "refused", "refused by the stability guard: "
                          + "; ".join(lim.message for lim in refused), 4)
    # compile (or load from the cache) this setting's kernels first: the wall time is the run's own
    from core.simulation import Simulation
    Simulation(load_scene(scene, reg, list(overrides)), reg).run(steps=2)
    if guard_note:                          # in the output from its first flush on (a resume keeps it)
        runner.record(stability_guard_failures=guard_note)
    if guard_warnings:
        runner.record(stability_guard_warnings=guard_warnings)
    t0 = time.perf_counter()
    code = runner.execute()
    wall = time.perf_counter() - t0
    _set_attr(out, "run_wall_time", wall)   # the whole case's wall time (warm-up and every passage)
    row = summarize(name, out)
    row["wall_time_s"] = wall
    row["exit_code"] = code
    return row


_NUMBERS = ("target_velocity_m_s", "average_velocity_m_s", "body_force_N_m3", "max_porosity", "max_porosity_x_m",
            "concentration_ratio_30s", "max_volume_drift", "simulated_wall_time_s", "max_odd_even_ratio",
            "pore_area_beyond_data", "membrane_thickness_nm")


def _set_attr(path, key, value):
    """Add a root attribute to a finished output file atomically (a copy, then a rename)."""
    import shutil

    import h5py
    tmp = f"{path}.tmp"
    shutil.copyfile(path, tmp)
    with h5py.File(tmp, "r+") as h5:
        h5.attrs[key] = value
    os.replace(tmp, path)


def _case_task(args):
    name, scene, out, overrides = args
    console.info(f"[{name}] {'resuming' if _resumable(out) else 'running'} ...")
    return run_case(name, scene, out, overrides)


def summarize(name: str, path) -> dict:
    """The summary row of one finished (or failed) case, read from its output."""
    import h5py

    from plugins.study.plot import _text          # an HDF5 string attribute as str (bytes or str)
    with h5py.File(path, "r") as h5:
        a = h5.attrs
        s = h5["series"] if "series" in h5 else {}
        drift = 0.0
        for m in ("cell", "nucleus"):
            key = f"{m}_volume"
            if key in s and len(s[key]):
                v = np.asarray(s[key][()])
                rel = v / v[0] - 1.0        # against the first sample: the warm-ups hold the membranes still
                drift = max(drift, float(np.abs(rel).max()))
        val = lambda k, default=float("nan"): (float(a[k]) if k in a else default)  # noqa: E731
        status = _text(a.get("status", "?"))
        return {"case": name, "label": CASES[name]["label"] if name in CASES else name, "status": status,
                "target_velocity_m_s": val("target_velocity"),
                # in the reading the target was for (protocol.velocity_reading): 'transit' or 'passage'
                "average_velocity_m_s": val("passage_average_cell_velocity" if _text(a.get("velocity_reading"))
                                            == "passage" else "average_cell_velocity"),
                "body_force_N_m3": val("body_force"),
                "max_porosity": val("max_porosity"), "max_porosity_x_m": val("max_porosity_centroid_x"),
                "concentration_ratio_30s": val("concentration_ratio_final"),     # at loading_duration_s (30 s)
                "loading_duration_s": val("loading_duration", None),
                "max_volume_drift": drift, "simulated_wall_time_s": val("wall_time"),
                "max_odd_even_ratio": val("max_odd_even_ratio"),
                "pore_area_beyond_data": val("pore_area_beyond_data"),
                "membrane_thickness_nm": val("membrane_thickness") * 1e9,
                "passage_velocity_m_s": val("passage_average_cell_velocity"),
                # the transit reading by the centroid of the cell's volume (not by the vertex mean, the study's)
                "volume_centroid_velocity_m_s": val("volume_centroid_average_cell_velocity"),
                "lost_physics": str(a.get("lost_physics", "")),
                "guard": str(a.get("stability_guard_failures", "")),
                "guard_warnings": str(a.get("stability_guard_warnings", "")),
                "failure": str(a["failure"]) if "failure" in a else ""}


def _with_progress(runner, name: str, interval: float = 30.0):
    """The case's runner reports its stages and, every ``interval`` s of wall time, plain progress lines that
    start with the case's name (several cases may share the terminal)."""
    runner.quiet, runner.case = False, name
    runner.progress_interval = max(runner.progress_interval, interval)
    return runner




def _status(path) -> tuple[str | None, bool]:
    """(status, holds a checkpoint) of a case file; (None, False) when there is none or it is unreadable."""
    path = Path(path)
    if not path.is_file():
        return None, False
    import h5py
    try:
        with h5py.File(path, "r") as h5:
            s = h5.attrs.get("status")
            return (s.decode() if isinstance(s, bytes) else s), "checkpoint" in h5
    except OSError:
        return None, False


def _resumable(path) -> bool:
    """A case file that was interrupted or killed mid-run and holds a checkpoint."""
    status, checkpoint = _status(path)
    return status in ("interrupted", "running") and checkpoint


def _finished(path) -> bool:
    return _status(path)[0] == "finished"


def run_sweep(out_dir, cases=tuple(CASES), quick=False, jobs=1, scheduler=None, overrides=(),
              log=print, bundle: str = "validated", setting: str | None = None) -> list[dict]:
    """Run (or reuse) every case of the study's sweep; returns the summary rows in the order of ``cases``."""
    return run_cases(out_dir, {name: case_scene(name, quick, bundle, setting) for name in cases}, jobs, scheduler,
                     overrides, log)


def run_cases(out_dir, scenes: dict, jobs=1, scheduler=None, overrides=(), log=print) -> list[dict]:
    """Run (or reuse from ``out_dir/cases``) the scene of every named case; rows in the order of ``scenes``."""
    out_dir = Path(out_dir)
    (out_dir / "cases").mkdir(parents=True, exist_ok=True)
    todo, rows, same, groups = [], {}, {}, {}
    for name, scene in scenes.items():
        digest = scene_hash(scene, overrides)
        groups.setdefault(digest, []).append((name, Path(out_dir) / "cases" / f"{name}-{digest}.h5", scene))
    for members in groups.values():
        # cases with the same scene (W2-fine is V2-L2-W2 once a setting sets both grids alike) run once and
        # the result is filed under each name; a finished one, whichever it is, serves the others
        done = {name for name, path, _ in members if _finished(path)}
        for name, path, _ in members:
            if name in done:
                rows[name] = summarize(name, path) | {"wall_time_s": _attr(path, "run_wall_time"),
                                                      "exit_code": 0, "cached": True}
                log(f"[{name}] cached: {path.name}")
        # the one that serves the others: a finished one, else one with a checkpoint to go on from, else the
        # first (which then runs)
        rep = next((m for m in members if m[0] in done), None) or \
            next((m for m in members if _resumable(m[1])), members[0])
        if not done:
            todo.append((rep[0], rep[2], str(rep[1])))
        for name, path, _ in members:
            if name not in done and name != rep[0]:
                same[name] = (rep[:2], path)
    if todo and scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            from core.errors import SceneError
            raise SceneError("--scheduler", scheduler, 'needs dask: pip install -e ".[cluster]"') from None
        with Client(scheduler) as client:
            futures = client.map(run_case, [t[0] for t in todo], [t[1] for t in todo], [t[2] for t in todo],
                                 [list(overrides)] * len(todo), pure=False)
            for fut in futures:
                r = fut.result()
                rows[r["case"]] = r
                log(_row_line(r))
    elif todo:
        from core.pool import run_tasks

        def done(r):
            rows[r["case"]] = r
            log(_row_line(r))
        # Ctrl-C (or SIGTERM) in a case stops the sweep, not just that case
        run_tasks(_case_task, [(n, s, p, list(overrides)) for n, s, p in todo], jobs, on_result=done,
                  stop=lambda r: r["exit_code"] in INTERRUPTED)
    for name, ((orig, orig_path), path) in same.items():
        if orig in rows and _finished(orig_path):
            _file_as(orig_path, path)
            rows[name] = summarize(name, path) | {"wall_time_s": 0.0, "exit_code": 0, "cached": True,
                                                  "same_as": orig}
            log(f"[{name}] the same scene as {orig}: its result")
        elif orig in rows:              # the original failed: so did this one
            rows[name] = dict(rows[orig], case=name, same_as=orig, label=case_label(name, scenes[name]))
    for r in rows.values():
        r.setdefault("cached", False)
    return [rows[n] for n in scenes]


def _file_as(src: Path, dst: Path):
    """``dst`` holds what ``src`` holds: a hard link where the file system allows one, else a copy. Either is
    made under a temporary name and then renamed, so a half-written file is never taken for a finished case; an
    unfinished ``dst`` of the same scene (a failed earlier try, which the sweep would rerun anyway) is replaced."""
    if dst.exists() and os.path.samefile(src, dst):
        return
    tmp = dst.with_name(dst.name + ".tmp")
    tmp.unlink(missing_ok=True)
    try:
        os.link(src, tmp)
    except OSError:
        import shutil
        shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def _attr(path, key):
    import h5py
    with h5py.File(path, "r") as h5:
        return float(h5.attrs[key]) if key in h5.attrs else float("nan")


def _row_line(r: dict) -> str:
    if r["status"] != "finished":
        return f"[{r['case']}] {r['status']}: {r['failure']}"
    return (f"[{r['case']}] {r['average_velocity_m_s'] * 1e3:.0f} mm/s, max porosity {r['max_porosity']:.3g}, "
            f"C/Cb({r.get('loading_duration_s') or 30.0:g} s) {r['concentration_ratio_30s']:.3g}, "
            f"{r['wall_time_s']:.0f} s")


# -------------------------------------------------------------------------------------------- reporting
COLUMNS = (("case", "case"), ("status", "status"), ("average_velocity_m_s", "V avg (m/s; the target's reading)"),
           ("target_velocity_m_s", "target (m/s)"), ("body_force_N_m3", "body force (N/m^3)"),
           ("max_porosity", "max porosity"), ("max_porosity_x_m", "at x (m)"),
           ("concentration_ratio_30s", "C/Cb (30 s)"), ("max_volume_drift", "max volume drift"),
           ("max_odd_even_ratio", "odd-even ratio"), ("pore_area_beyond_data", "pore area beyond data"),
           ("membrane_thickness_nm", "L (nm)"), ("wall_time_s", "wall time (s)"))


def _fmt(v) -> str:
    if isinstance(v, float):
        return "n/a" if not np.isfinite(v) else f"{v:.4g}"
    return str(v)


def write_tables(rows: list[dict], out_dir: Path) -> tuple[Path, Path]:
    out_dir = Path(out_dir)
    csv_path, md_path = out_dir / "summary.csv", out_dir / "summary.md"
    tmp = csv_path.with_name(csv_path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        extra = ("passage_velocity_m_s", "lost_physics", "guard", "guard_warnings", "fidelity", "loading_duration_s",
                 "volume_centroid_velocity_m_s")
        w.writerow([k for k, _ in COLUMNS] + ["cached", "failure", *extra])
        for r in rows:
            w.writerow([r.get(k, "") for k, _ in COLUMNS] + [r.get("cached", False), r.get("failure", "")]
                       + [r.get(k, "") for k in extra])
    os.replace(tmp, csv_path)
    # the loading's duration is 30 s unless loading_model.duration says otherwise: the header says which
    durations = {r.get("loading_duration_s") for r in rows if r.get("status") == "finished"} - {None}
    duration = (f"{durations.pop():g} s" if len(durations) == 1 else "end of loading; see loading_duration_s"
                if durations else "30 s")
    headers = [f"C/Cb ({duration})" if k == "concentration_ratio_30s" else h for k, h in COLUMNS]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        cells = [_fmt(r.get(k, "")) for k, _ in COLUMNS]
        if r.get("cached"):
            cells[-1] = "cached"
        lines.append("| " + " | ".join(cells) + " |")
    notes = [f"* {r['case']}: " + "; ".join(x for x in (r.get("guard") and "stability check failed, run as the "
                                                        "bundle asks: " + r["guard"],
                                                        r.get("guard_warnings") and "stability check warned: "
                                                        + r["guard_warnings"],
                                                        r.get("lost_physics") and "reported, not stopped: "
                                                        + r["lost_physics"]) if x)
             for r in rows if r.get("guard") or r.get("guard_warnings") or r.get("lost_physics")]
    if notes:
        lines += ["", "What the checks found and the run went on with:", ""] + notes
    fid = {}
    for r in rows:
        if r.get("fidelity"):
            fid.setdefault(r["fidelity"], []).append(r["case"])
    if fid:
        lines += ["", "Fidelity (the shipped charts: speed against accuracy, `squeezelab chart`; grid refinement, "
                  "docs/grid_chart.py):", ""]
        lines += [f"* {', '.join(names)}: {text}" for text, names in fid.items()]
    tmp = md_path.with_name(md_path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, md_path)
    return csv_path, md_path


def case_fidelity(scene: dict, bundle: str = "validated", setting: str | None = None, quick: bool = False,
                  overrides=()) -> str:
    """The fidelity of a case's numbers from the shipped charts (V2/L2/W2): the speed-accuracy chart
    (plugins/data/study_chart.csv, errors against dx 0.5 um with 3000 vertices) and the grid-refinement chart
    (plugins/data/grid_chart.csv, errors against dx 0.3 um with 6000 vertices, the finest point run), each
    matched on the case's grid spacing, time step and vertex count; 'not charted' where neither has the row.
    A ``setting`` (reproduce --setting) that changes more than those is referred to its own chart row; a
    ``quick`` sweep (a looser warm-up and velocity tolerance than any chart row) is not charted, and ``--set``
    changes beyond those paths and the precision are named beside the chart's figures, which do not have them."""
    from core.fidelity import read_chart
    from core.scene import get_path as get, override_paths
    from plugins.plugin import squeezelab_fidelity_charts
    from plugins.study.chart import SETTINGS
    if bundle != "validated":
        return f"not charted (the charts are the validated bundle's, not {bundle!r}'s)"
    keys = ("units.grid_spacing", "units.time_step", "membrane_model.cell.vertices")
    if quick:
        loose = ", ".join(f"{k} = {v:g}" for k, v in QUICK.items() if k not in keys)
        return f"not charted (--quick: {loose}, which no chart row has)"
    given = {p for o in overrides for p in override_paths(str(o))}
    unmatched = sorted(given - set(keys) - {"fluid.precision"})

    def changed_beyond(paths):          # the run's other changes, which no chart row has
        return f"; this run also changes {', '.join(paths)}, which the charts do not" if paths else ""
    also = changed_beyond(unmatched)
    base = tomllib.loads(SCENE.read_text())
    charts = squeezelab_fidelity_charts()
    want = tuple(get(scene, k) for k in keys)
    if setting:
        other = sorted(set(SETTINGS[setting][1]) - set(keys))
        if other:
            charted = {r["setting"] for c in charts.values() for r in read_chart(c)}
            row = SETTINGS[setting][1]
            # the case's grid, time step or mesh apart from the row's (W1 and W2-fine run at 0.6 um; a --set),
            # or a --set of a path the setting itself changes (it may undo the setting)
            moved = [k for k, w in zip(keys, want)
                     if not (row.get(k, get(base, k)) is not None and w is not None
                             and math.isclose(row.get(k, get(base, k)), w, rel_tol=1e-9))]
            moved += sorted(p for p in given & set(row) if p not in moved)
            rest = [p for p in unmatched if p not in row]
            also = changed_beyond(rest)
            if moved:
                return (f"not charted (setting {setting!r} with {', '.join(moved)} set apart from its chart row)"
                        + also)
            if setting not in charted:
                return (f"not charted (setting {setting!r} changes {', '.join(other)}; no shipped chart has its "
                        f"row: `squeezelab chart` measures it)" + also)
            return (f"setting {setting!r} ({', '.join(other)} changed): the chart's row of that setting, for "
                    "V2/L2/W2 (`squeezelab chart`)" + also)

    def match(rows):
        for r in rows:
            # the precision is not matched: float32 moves the chart's observables by 2.5e-5 at most (its f32 row)
            if set(r["changes"]) - set(keys) - {"fluid.precision"}:
                continue
            have = tuple(r["changes"].get(k, get(base, k)) for k in keys)
            if all(h is not None and w is not None and math.isclose(h, w, rel_tol=1e-9) for h, w in zip(have, want)):
                return r
        return None

    def errors(r):
        pct = lambda x: f"{x:.1%}" if x >= 0.01 else f"{x:.2%}"  # noqa: E731
        e = [pct(r["errors"][k]) for k in ("max_porosity", "concentration_ratio_30s")]
        shape = {k: r["errors"][k] for k in ("D_at_x_m", "H_at_x_m", "velocity_at_x_m") if k in r["errors"]}
        worst = max(shape, key=shape.get) if shape else None
        rest = (f", and D, H, V at x_m by up to {pct(shape[worst])} ({worst.split('_at_')[0]})" if worst else "")
        return f"max porosity off by {e[0]}, C/C_b(30 s) by {e[1]}" + rest

    parts = []
    r = match(read_chart(charts["study"]))
    if r is not None:
        parts.append(f"{r['label']}: the speed-accuracy chart's reference (dx 0.5 um, 3000 v)" if r["reference"]
                     else f"{r['label']}: against the speed-accuracy chart's reference (dx 0.5 um, 3000 v), "
                          + errors(r))
    grid = read_chart(charts["study-grid"])
    r = match(grid)
    finest = next(g for g in grid if g["reference"])
    finest = SETTINGS[finest["setting"]][0] if finest["setting"] in SETTINGS else finest["label"]
    if r is not None:
        parts.append(f"the grid-refinement chart's finest point ({finest}; not itself shown converged)"
                     if r["reference"] else f"against the finest grid run ({finest}), " + errors(r))
        if len(parts) == 1:
            parts[0] = SETTINGS.get(r["setting"], (r["label"],))[0] + ": " + parts[0]
    if not parts:
        dx, dt, nv = want
        return f"dx {dx * 1e6:g} um, dt {dt:g} s, {nv} vertices: not charted"
    return "; ".join(parts) + " (V2/L2/W2)" + also


EXCESS_FACTOR = 1.5
"""Where the study gives a ratio, PASS needs our excess (ratio - 1) within this factor of the study's."""


def verdict(ratio: float, study: float | None, companion: float | None = None) -> tuple[str, str]:
    """(PASS/FAIL/n/a, the reason) of one conclusion. ``ratio`` is NaN where a case did not finish and inf where
    only the denominator case loads nothing. Without ``companion`` (rule RISES) the sign must hold (ratio > 1);
    where the study gives a number, our excess ratio - 1 must also lie within EXCESS_FACTOR of the study's
    (ratio - 1). With ``companion`` (rule SMALLER_STEP, our ratio of the step the study contrasts this one with)
    the step must be the smaller, |ratio - 1| < |companion - 1|, beside a step that rises: the study contrasts
    it with "around 60% enhancement" and "doubled", so beside a fall there is no contrast to hold."""
    if companion is not None:
        if np.isnan(ratio) or np.isnan(companion):
            return "n/a", "a case did not finish"
        if companion <= 1.0:
            return "FAIL", (f"the step the study contrasts it with does not rise ({companion - 1:+.1%}), so there is "
                            "no contrast to hold")
        step, other = abs(ratio - 1.0), abs(companion - 1.0)
        if step < other:
            return "PASS", f"a smaller step ({ratio - 1:+.1%}) than the one the study contrasts it with ({companion - 1:+.1%})"
        return "FAIL", (f"a step of {ratio - 1:+.1%}, not smaller than the one the study contrasts it with "
                        f"({companion - 1:+.1%}): the study finds this one not significant beside that")
    if np.isnan(ratio):
        return "n/a", "a case did not finish"
    if ratio <= 1.0:
        return "FAIL", "the sign is reversed"
    if np.isinf(ratio):
        return (("PASS", "the sign holds: only the denominator case loads nothing") if study is None else
                ("FAIL", "the denominator case loads nothing: the excess is unbounded"))
    if study is None:
        return "PASS", "the sign holds (the study gives no number)"
    k = (ratio - 1.0) / (study - 1.0)
    if 1.0 / EXCESS_FACTOR <= k <= EXCESS_FACTOR:
        return "PASS", f"the sign holds and the excess is {k:.2f} x the study's"
    return "FAIL", f"the sign holds, but the excess is {k:.2f} x the study's (allowed {1 / EXCESS_FACTOR:.2f}-" \
                   f"{EXCESS_FACTOR:g})"


def loading_ratio(a: float, b: float) -> float:
    """a / b of two cases' C/C_b: NaN where either did not finish or neither loads any drug, inf where only b
    loads nothing."""
    if not (np.isfinite(a) and np.isfinite(b)) or (a == 0.0 and b == 0.0):
        return float("nan")
    return a / b if b > 0 else float("inf")


def velocity_slope(c: dict, v: dict) -> float | None:
    """d ln(C/C_b) / d ln V of the sweep's own velocity cases (V1 to V3, else the pair of the three that
    finished, by their measured velocities), or None where fewer than two finished."""
    got = [n for n in ("V1", "V2-L2-W2", "V3") if np.isfinite(c.get(n, np.nan)) and c[n] > 0
           and np.isfinite(v.get(n, np.nan)) and v[n] > 0]
    if len(got) < 2 or v[got[0]] == v[got[-1]]:
        return None
    lo, hi = got[0], got[-1]
    return float(np.log(c[hi] / c[lo]) / np.log(v[hi] / v[lo]))


def trend_report(rows: list[dict]) -> list[dict]:
    """The study's conclusions, each with our ratio of C/C_b at 30 s beside the study's and the verdict of
    ``verdict`` (the sign, and the size where the study gives one; or the smaller step).

    The velocity targeting lets each case land within protocol.velocity_tolerance of its target, so two cases
    compared at one velocity may have run at velocities a few per cent apart. Each trend carries that
    mismatch, ln((V_a / target_a) / (V_b / target_b)), and the share of ln(ratio) it can explain, the
    sweep's own velocity slope d ln C / d ln V times it (``velocity_band``; None without two velocity cases).
    A verdict the ratio's ends of that band would give differently (ratio x exp(-+band)) is UNDECIDED: the
    targeting's residual alone could change it. A sign that fails far from its number, for example, stays FAIL."""
    fin = {r["case"]: r for r in rows}
    c = {n: (r["concentration_ratio_30s"] if r["status"] == "finished" else float("nan")) for n, r in fin.items()}
    vel = {n: r.get("average_velocity_m_s", float("nan")) for n, r in fin.items()}
    rel = {n: r.get("average_velocity_m_s", float("nan")) / r.get("target_velocity_m_s", float("nan"))
           if r.get("target_velocity_m_s") else float("nan") for n, r in fin.items()}
    slope = velocity_slope(c, vel)
    out = []
    for title, num, den, study, rule in TRENDS:
        if num not in c or den not in c:
            continue
        ratio = loading_ratio(c[num], c[den])
        companion = None
        if isinstance(rule, tuple):
            a, b = rule[1], rule[2]
            companion = loading_ratio(c.get(a, np.nan), c.get(b, np.nan))
        v, why = verdict(ratio, study, companion)
        if companion is not None and not (rule[1] in c and rule[2] in c):
            v, why = "n/a", f"the step it is contrasted with ({rule[1]} / {rule[2]}) was not run"
        elif np.isnan(ratio) and np.isfinite(c[num]) and np.isfinite(c[den]):
            v, why = "n/a", "neither case loads any drug"
        mismatch = float(np.log(rel[num] / rel[den])) if rel[num] > 0 and rel[den] > 0 else float("nan")
        band = abs(slope * mismatch) if slope is not None and np.isfinite(mismatch) else None
        if (companion is None and band and np.isfinite(ratio) and ratio > 0 and v != "n/a"
                and verdict(ratio * np.exp(-band), study)[0] != verdict(ratio * np.exp(band), study)[0]):
            v, why = "UNDECIDED", (f"ln(ratio) = {np.log(ratio):+.4f}: the velocity targeting's residual could change "
                                   f"the verdict: the cases ran {mismatch:+.2%} apart against their targets, worth "
                                   f"+-{band:.4f} at the sweep's slope d ln C / d ln V = {slope:.3f}")
        study_says = (f"{study:.2f}" if study else "rises (no number)") if companion is None else \
            f"not significant beside {rule[1]} / {rule[2]}"
        out.append({"trend": title, "ours": ratio, "study": study, "study_says": study_says, "verdict": v,
                    "reason": why, "cases": f"{num} / {den}", "velocity_mismatch": mismatch,
                    "velocity_band": band})
    return out


def write_trends(trends: list[dict], out_dir: Path, rows: list[dict] = ()) -> Path:
    lines = ["| conclusion | cases | our C/Cb ratio | study's | verdict | why | velocities against targets (band in ln C) |",
             "|---|---|---|---|---|---|---|"]
    for t in trends:
        m, band = t.get("velocity_mismatch", float("nan")), t.get("velocity_band")
        residual = "n/a" if not np.isfinite(m) else f"{m:+.2%}" + (f" (+-{band:.4f})" if band is not None else "")
        lines.append(f"| {t['trend']} | {t['cases']} | {_fmt(t['ours'])} | {t['study_says']} | {t['verdict']} | "
                     f"{t['reason']} | {residual} |")
    lines += ["", f"PASS: the sign holds and, where the study gives a ratio, our excess (ratio - 1) is within a factor "
                  f"{EXCESS_FACTOR:g} of the study's; for a step the study calls not significant beside another, "
                  "ours is the smaller of the two, and the other rises. UNDECIDED: the velocity targeting's "
                  "residual (the cases' measured velocities against their targets, at the sweep's own d ln C / "
                  "d ln V) could change the verdict."]
    fid = sorted({f"{r['case']}: {r['fidelity']}" for r in rows if r.get("fidelity")})
    if fid:
        lines += ["", "Fidelity of the cases' numbers:", ""] + [f"* {f}" for f in fid]
    path = Path(out_dir) / "trends.md"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path


def plot_sweeps(rows: list[dict], out_dir: Path, paths: dict) -> list[Path]:
    """Figs. 6, 8, 10, 12 equivalents: centre velocity, D, H, porosity against the centroid x, and
    C/C_b against time, one curve per case of the sweep."""
    import h5py

    from plugins.study.plot import MM_S, UM, _constriction, _figure, _save, read_run, released
    done = {r["case"] for r in rows if r["status"] == "finished"}
    labels = {r["case"]: r.get("label") or CASES[r["case"]]["label"] for r in rows}
    written = []
    for group, (stem, names, title) in SWEEPS.items():
        names = [n for n in names if n in done]
        if not names:
            continue
        fig = _figure(figsize=(7.0, 11.0), layout="constrained")
        axes = fig.subplots(5, 1)
        for k, name in enumerate(names):
            run = read_run(paths[name])
            s = released(run)
            x = s["cell_centroid_x"] * UM
            colour = f"C{k}"
            with h5py.File(paths[name], "r") as h5:
                t = np.asarray(h5["series/time"][()])
                por = np.asarray(h5["series/porosity"][()]) if "porosity" in h5["series"] else None
                lt = np.asarray(h5["loading/time"][()]) if "loading/time" in h5 else None
                lc = np.asarray(h5["loading/concentration_ratio"][()]) if lt is not None else None
            keep = t >= s["time"][0]
            for ax, key, scale in ((axes[0], "cell_velocity", MM_S), (axes[1], "cell_axial_length", UM),
                                   (axes[2], "cell_height", UM)):
                ax.plot(x, s[key] * scale, color=colour, label=labels[name])
            if por is not None:
                axes[3].plot(x, por[keep][: len(x)], color=colour)
            if lt is not None:
                axes[4].plot(lt, lc, color=colour)
            if k == 0:
                for ax in axes[:4]:
                    _constriction(ax, run["attrs"], labels=ax is axes[0])
        for ax, label in zip(axes, ("centre velocity (mm/s)", "axial length D (µm)", "height H (µm)", "porosity",
                                    "C / C_b")):
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        for ax in axes[:4]:
            ax.set_xlabel("cell centroid x (µm)")
        axes[4].set_xlabel("time since the loading's start (s; the maximum porosity or the first open pore)")
        axes[0].legend(fontsize=8)
        fig.suptitle(title)
        written.append(_save(fig, Path(out_dir) / f"{stem}.png"))
    return written


# ---------------------------------------------------------------------------------------------- command
def add_arguments(p):
    from core.scene import add_override_arguments
    p.add_argument("--quick", action="store_true",
                   help="coarse cell (1000 vertices), looser tolerances, no mesh output: a smoke test; with "
                        "--setting, the values the setting names itself (e.g. v3000-dx0.5's grid and 3000 "
                        "vertices) are kept and the rest of --quick applies")
    p.add_argument("--jobs", type=int, default=1, help="cases run in parallel on local processes")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the cases on a Dask distributed cluster (pip install -e '.[cluster]')")
    p.add_argument("-o", "--output", default="reproduction", help="output folder (default ./reproduction)")
    p.add_argument("--cases", default=",".join(CASES), help="comma-separated subset of: " + ", ".join(CASES))
    add_override_arguments(p, "override a scene value in every case, e.g. --set membrane_model.cell.vertices=1000")
    p.add_argument("--setting", default=None, metavar="NAME",
                   help="a setting of the speed-accuracy chart applied to every case (squeezelab chart's names, e.g. "
                        "'v3000-dx0.5-dt7.5ns': the 0.5 um grid and a 3000-vertex cell at a 7.5 ns time step, the "
                        "porosity's recommended fidelity: within 0.06 %% of 'v3000-dx0.5' on V2/L2/W2 and 0.2 %% "
                        "across the sweep, at a third of its steps); "
                        "W1 and W2-fine then run on its grid too, and velocity targeting starts from the forces "
                        "measured at that setting where they are known")
    p.add_argument("--bundle", default="validated", choices=sorted(BUNDLES),
                   help="the scene the cases are built from: 'validated' (default, scenes/study_squeeze.toml) or "
                        "'study-literal' (Table II, Eq. 19, Eq. 26 taken literally, scenes/study_literal.toml)")


def run(args) -> int:
    from core.cli import jobs_option, names_option
    cases = list(names_option("--cases", args.cases, CASES, CASES))
    jobs_option(args.jobs)
    if args.setting is not None:
        from plugins.study.chart import SETTINGS
        if args.setting not in SETTINGS:
            from core.errors import SceneError
            raise SceneError("--setting", args.setting, "must be one of: " + ", ".join(SETTINGS))
    from core.cli import output_folder
    out_dir = output_folder("-o", args.output)
    log = console.info
    t0 = time.perf_counter()
    from core.registry import default_registry
    from core.scene import load_scene
    reg = default_registry()
    from core.errors import SceneError
    for n in cases:          # bad input is reported before anything runs
        try:
            load_scene(case_scene(n, args.quick, args.bundle, args.setting), reg, list(args.set))
        except SceneError as e:
            raise SceneError(e.path, e.value, e.allowed, "; ".join(
                x for x in (e.hint, f"in the case {n}; --cases picks the cases") if x)) from None
    try:
        rows = run_sweep(out_dir, cases, args.quick, args.jobs, args.scheduler, args.set, log, args.bundle,
                         args.setting)
    except KeyboardInterrupt:
        print(f"interrupted: the finished cases in {out_dir / 'cases'} are kept, and an interrupted case goes on "
              "from its checkpoint when the same command is run again", file=sys.stderr)
        return 130
    paths = {n: case_path(out_dir, n, args.quick, args.set, args.bundle, args.setting) for n in cases}
    from core.scene import apply_overrides
    for r in rows:          # how far each number is from the chart's finest setting
        scene = apply_overrides(case_scene(r["case"], args.quick, args.bundle, args.setting), list(args.set))
        r["fidelity"] = case_fidelity(scene, args.bundle, args.setting, args.quick, args.set)
        r["label"] = case_label(r["case"], scene)
    csv_path, md_path = write_tables(rows, out_dir)
    trends = trend_report(rows)
    trends_path = write_trends(trends, out_dir, rows)
    figures = plot_sweeps(rows, out_dir, paths)
    print(md_path.read_text())
    for t in trends:
        print(f"{t['verdict']:<4} {t['trend']}: ours {_fmt(t['ours'])} (study: {t['study_says']}): {t['reason']}")
    print(f"wrote {csv_path}, {md_path}, {trends_path}, " + ", ".join(str(f) for f in figures)
          + f" in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    failed = [r["case"] for r in rows if r["status"] != "finished"]
    return 3 if failed else 0
