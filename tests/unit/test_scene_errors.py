"""Every class of bad input gets one clear message naming the TOML path, the value and what is allowed."""
import subprocess
import sys
from pathlib import Path

import pytest

from core.errors import SceneError
from core.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]


def channel(**geometry):
    return {"components": {"flow_solver": "lbm-d3q19", "collision": "trt", "geometry": "channel"},
            "geometry": geometry}


def error_of(registry, scene, overrides=()):
    from core.simulation import Simulation
    with pytest.raises(SceneError) as e:
        Simulation(load_scene(scene, registry, list(overrides)), registry)
    return e.value


@pytest.mark.parametrize("scene, path, words", [
    ({"fluid": {"viscosity": -1e-3}}, "fluid.viscosity", "> 0"),
    ({"fluid": {"viscositty": 1e-3}}, "fluid.viscositty", "unknown key"),
    ({"fluid": {"density": "water"}}, "fluid.density", "a number"),
    ({"fluid": {"precision": "f16"}}, "fluid.precision", "'f64', 'f32'"),
    ({"fluid": {"driving": {"mode": "pressure"}}}, "fluid.driving.mode", "one of"),
    ({"fluid": {"driving": {"body_force": [1.0, 2.0]}}}, "fluid.driving.body_force", "list of 3"),
    ({"geometry": {"constriction_width": 20e-6}}, "geometry.constriction_width", "smaller than the channel width"),
    ({"geometry": {"constriction_length": 70e-6}}, "geometry.constriction_length", "shorter than the channel"),
    ({"units": {"grid_spacing": 2e-6}}, "geometry.constriction_width", "resolved by only"),
    ({"units": {"time_step": -1.0}}, "units.time_step", "> 0"),
    ({"components": {"collision": "mrt"}}, "components.collision", "available: bgk, trt"),
    ({"components": {"flux_capacitor": "x"}}, "components.flux_capacitor", "unknown component kind"),
    ({"gemoetry": {}}, "gemoetry", "unknown table"),
    ({"run": {"warmup": {"tolerance": 0}}}, "run.warmup.tolerance", "> 0"),
    ({"collision": {"magic_parameter": -1}}, "collision.magic_parameter", "must lie in"),
])
def test_bad_input_names_path_value_and_allowed(registry, scene, path, words):
    base = channel()
    for k, v in scene.items():
        base.setdefault(k, {}).update(v) if isinstance(v, dict) else base.__setitem__(k, v)
    err = error_of(registry, base)
    assert err.path == path
    assert words in str(err)
    assert path in str(err)


def test_relaxation_time_at_or_below_one_half_is_refused(registry):
    # nu -> tiny viscosity: tau -> 1/2
    err = error_of(registry, channel(), ["fluid.viscosity=1e-9"])
    assert err.path == "fluid.viscosity" and "1/2" in str(err)


def test_table_for_a_component_not_in_the_scene(registry):
    scene = {"components": {"geometry": "slab", "flow_solver": "lbm-d3q19", "collision": "bgk"},
             "collision": {"magic_parameter": 0.25}}
    err = error_of(registry, scene)
    assert err.path == "collision" and "takes no options" in str(err)


def test_override_is_validated_like_the_file(registry):
    err = error_of(registry, channel(), ["geometry.constriction_width=-4.8e-6"])
    assert err.path == "geometry.constriction_width"
    err = error_of(registry, channel(), ["geometry.constriction_width"])
    assert "PATH=VALUE" in str(err)


def test_override_changes_the_scene(registry):
    sc = load_scene(channel(), registry, ["geometry.constriction_width=6e-6", "fluid.precision=f32"])
    assert sc.configs["geometry"].constriction_width == 6e-6
    assert sc.configs["flow_solver"].precision == "f32"
    assert "constriction_width = 6e-06" in sc.source


def test_missing_and_malformed_files(registry, tmp_path):
    with pytest.raises(SceneError, match="file not found"):
        load_scene(tmp_path / "nope.toml", registry)
    bad = tmp_path / "bad.toml"
    bad.write_text("[fluid\nviscosity = 1")
    with pytest.raises(SceneError, match="not valid TOML"):
        load_scene(bad, registry)


def test_cli_exits_2_without_traceback(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text((ROOT / "scenes" / "channel.toml").read_text())
    r = subprocess.run([sys.executable, "-m", "core.cli", "run", str(scene), "-o", str(tmp_path / "o.h5"),
                        "--set", "geometry.constriction_width=30e-6"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert "geometry.constriction_width = 3e-05" in r.stderr and "smaller than the channel width" in r.stderr
    assert not (tmp_path / "o.h5").exists()


def test_a_kind_listing_several_components_gets_one_sub_table_each(registry):
    base = {"components": {"geometry": "slab", "membrane_model": "oif-neohookean", "contact": ["morse", "soft-sphere-wall"]},
            "geometry": {"height": 20e-6}, "membrane_model": {"cell": {"radius": 3e-6, "center": [2e-6, 10e-6, 2e-6]}}}
    sc = load_scene(dict(base, contact={"morse": {"epsilon": 2e-14}}), registry)
    assert sc.components["contact"] == ("morse", "soft-sphere-wall")
    assert sc.configs["contact"]["morse"].epsilon == 2e-14
    with pytest.raises(SceneError) as e:
        load_scene(dict(base, contact={"mors": {}}), registry)
    assert e.value.path == "contact.mors" and "morse, soft-sphere-wall" in str(e.value)
    with pytest.raises(SceneError, match="names a component twice"):
        load_scene(dict(base, components=dict(base["components"], contact=["morse", "morse"])), registry)
    with pytest.raises(SceneError) as e:
        load_scene(dict(base, contact={"morse": {"epsilon": -1.0}}), registry)
    assert e.value.path == "contact.morse.epsilon"


def test_constriction_too_wide_to_block_any_node(registry):
    err = error_of(registry, channel(constriction_width=14.5e-6))
    assert err.path == "geometry.constriction_width" and "blocks no grid node" in str(err)


def test_a_scene_that_builds_nothing_is_refused(registry):
    """An empty or comment-only scene used to give '0 limits: all pass' and a finished 0-step file."""
    from core.errors import SceneError
    from core.scene import load_scene
    for raw in ({}, {"components": {}}, {"run": {"steps": 10}}):
        with pytest.raises(SceneError, match="names no component"):
            load_scene(raw, registry)


def test_a_run_with_no_stop_condition_is_refused(tmp_path):
    import subprocess
    import sys
    from pathlib import Path
    scene = Path(__file__).resolve().parents[2] / "scenes" / "channel.toml"
    r = subprocess.run([sys.executable, "-m", "core.cli", "run", str(scene), "--set", "run.warmup.enabled=false"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 2 and "no stop condition" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not list(tmp_path.iterdir())


def test_a_folder_or_binary_file_as_the_scene_is_a_clear_error(tmp_path, registry):
    from core.errors import SceneError
    from core.scene import load_scene
    (tmp_path / "folder.toml").mkdir()
    with pytest.raises(SceneError, match="is a folder"):
        load_scene(tmp_path / "folder.toml", registry)
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(SceneError, match="not UTF-8.*0xff"):
        load_scene(tmp_path / "bin.toml", registry)


def test_an_unwritable_output_is_refused_before_the_run(tmp_path):
    from core.cli import claim_output
    from core.errors import SceneError
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(SceneError, match="which is a file"):
        claim_output(tmp_path / "a_file" / "out.h5", overwrite=False)
    with pytest.raises(SceneError, match="cannot be written"):
        claim_output(Path("/proc/out.h5"), overwrite=False)
    claim_output(tmp_path / "new" / "out.h5", overwrite=False)       # a new folder is made, nothing left in it
    assert list((tmp_path / "new").iterdir()) == []


def test_an_oversized_membrane_is_blamed_on_its_radius_not_its_center(registry):
    """A 40 um cell fits nowhere in the 15 um channel: the radius is named; a 12 um cell placed into the
    wall still has its center named."""
    from core.errors import SceneError
    from core.scene import load_scene
    from core.simulation import Simulation
    study = Path(__file__).resolve().parents[2] / "scenes" / "study_squeeze.toml"
    with pytest.raises(SceneError, match=r"membrane_model.cell.radius.*fits nowhere"):
        Simulation(load_scene(study, registry, ["membrane_model.cell.radius=2e-5"]), registry)
    with pytest.raises(SceneError, match=r"membrane_model.cell.center.*inside a wall.*it fits at"):
        Simulation(load_scene(study, registry, ["membrane_model.cell.center=[15e-6,3e-6,7.5e-6]"]), registry)
    # the 15 um x 15 um channel holds a sphere of radius 7.5 um at most: 7.6 um fits nowhere (before, the room
    # was the farthest node's distance + dx/2 = 8 um, and the center was blamed); 7.4 um fits at the centre
    with pytest.raises(SceneError, match=r"membrane_model.cell.radius.*farther than 7.5e-06 m.*fits nowhere"):
        Simulation(load_scene(study, registry, ["membrane_model.cell.radius=7.6e-6"]), registry)
    from membranes.model import deepest_point
    sim = Simulation(load_scene(study, registry, ["membrane_model.cell.radius=7.4e-6", "run.steps=1"]), registry)
    point, room = deepest_point(sim.context.component("flow_solver").geometry)
    assert room == pytest.approx(7.5e-6, rel=1e-6)           # half the channel's 15 um width and depth
    assert point[1:] == pytest.approx([7.5e-6, 7.5e-6], rel=1e-6)


def test_a_center_beyond_the_periodic_length_is_refused(registry):
    """The study channel is 65 um long (periodic in x): a cell centred at x = 80 um would be wrapped onto the
    lattice by the kernels while its positions (the passage's, the outputs') lie outside the channel."""
    from core.simulation import Simulation
    study = Path(__file__).resolve().parents[2] / "scenes" / "study_squeeze.toml"
    for name in ("cell", "nucleus"):
        with pytest.raises(SceneError, match=rf"membrane_model.{name}.center.*x = 8e-05 m, outside the periodic "
                                             r"length along x, 0 to 6.5e-05 m.*x = 1.5e-05 m"):
            Simulation(load_scene(study, registry, [f"membrane_model.{name}.center=[80e-6,7.5e-6,7.5e-6]"]),
                       registry)


def test_an_inline_table_override_merges_and_quoted_keys_are_read_as_toml(registry):
    """--set 'fluid={density=2000}' changes the density and keeps the scene's other fluid keys (it replaced
    the whole table, dropping the driving force); a quoted key names the same key as a bare one (the quotes
    were kept, so '"fluid".density' was an unknown table); a table given a plain value is an error."""
    study = Path(__file__).resolve().parents[2] / "scenes" / "study_squeeze.toml"
    base = load_scene(study, registry)
    merged = load_scene(study, registry, ["fluid={density=2000.0}"])
    assert merged.raw["fluid"]["density"] == 2000.0
    assert merged.raw["fluid"]["driving"] == base.raw["fluid"]["driving"]
    assert merged.raw["fluid"]["viscosity"] == base.raw["fluid"]["viscosity"]
    quoted = load_scene(study, registry, ['"fluid".density=2000.0', 'contact."soft-sphere-wall".cutoff=2e-7'])
    assert quoted.raw["fluid"] == merged.raw["fluid"]
    assert quoted.raw["contact"]["soft-sphere-wall"]["cutoff"] == 2e-7
    with pytest.raises(SceneError, match=r"^fluid = 3: is a table in the scene"):
        load_scene(study, registry, ["fluid=3"])
    with pytest.raises(SceneError, match=r"no key of a scene holds a dot"):
        load_scene(study, registry, ['"fluid.density"=2000.0'])
    with pytest.raises(SceneError, match=r"^fluid = \{\}: an empty inline table sets nothing"):
        load_scene(study, registry, ["fluid={}"])


def test_the_stored_scene_reads_back_the_same(registry):
    """The scene text written to /scene (core.scene.dump_toml) reads back to the same dict, with a string
    holding a newline and quotes (the hand-written writer produced invalid TOML for it)."""
    import tomllib
    from core.scene import dump_toml, load_scene
    study = Path(__file__).resolve().parents[2] / "scenes" / "study_squeeze.toml"
    scene = load_scene(study, registry, ['membrane_model.cell.mesh_file="a\\nb \\"c\\".off"'])
    assert tomllib.loads(scene.source) == scene.raw
    raw = {"x": {"s": 'line 1\nline "2"', "t": [1.0, 2e-6], "odd key": 1}}
    assert tomllib.loads(dump_toml(raw)) == raw


def test_unset_removes_a_table_in_order_with_set_and_names_what_is_there(registry, capsys):
    """--unset PATH (an override ~PATH) removes a key or table: the study's cell without its nucleus and Morse
    contact is the sweep's simple cell (plugins/study/reproduce.py builds it by removing the same entries) and
    builds one membrane; overrides apply in the order given; a path the scene does not have is refused with
    the keys that are there, and a command line takes --unset beside --set."""
    from core.cli import main
    from core.simulation import Simulation
    from plugins.study.reproduce import case_scene
    study = Path(__file__).resolve().parents[2] / "scenes" / "study_squeeze.toml"
    simple = ["~membrane_model.nucleus", "~contact.morse", 'components.contact=["soft-sphere-wall"]']
    scene = load_scene(study, registry, simple)
    want = load_scene(case_scene("simple"), registry).raw
    for table in ("membrane_model", "contact", "components"):
        assert scene.raw[table] == want[table]
    assert [m.name for m in Simulation(scene, registry).components["membrane_model"].membranes] == ["cell"]
    assert "viscosity" not in load_scene(study, registry, ["fluid.viscosity=2e-3", "~fluid.viscosity"]).raw["fluid"]
    again = load_scene(study, registry, ["~fluid.viscosity", "fluid.viscosity=2e-3"])
    assert again.raw["fluid"]["viscosity"] == 2e-3
    with pytest.raises(SceneError, match=r"^--unset = 'membrane_model.nuclues': the scene has no such key .*"
                                         r"membrane_model has: cell, .*nucleus$"):
        load_scene(study, registry, ["~membrane_model.nuclues"])
    with pytest.raises(SceneError, match=r"^--unset = 'a=b': give the dotted TOML path"):
        load_scene(study, registry, ["~a=b"])
    assert main(["check", str(study)]) == 0
    assert "contact.morse.epsilon" in capsys.readouterr().out            # the Morse contact's limits ...
    assert main(["check", str(study), "--unset", "membrane_model.nucleus", "--unset", "contact.morse",
                 "--set", 'components.contact=["soft-sphere-wall"]']) == 0
    assert "contact.morse" not in capsys.readouterr().out                # ... gone with it
    assert main(["check", str(study), "--unset", "contact.nope"]) == 2
    assert "--unset = 'contact.nope'" in capsys.readouterr().err
