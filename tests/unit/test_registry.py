"""The registry: our own components come through our entry points; a third-party package adds one."""
import importlib
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from core import hookspecs
from core.errors import SceneError
from core.registry import ComponentSpec, Registry, plugin_manager
from core.scene import load_scene

PLUGIN_DIR = Path(__file__).resolve().parents[1] / "thirdparty_plugin"


@pytest.fixture
def installed_thirdparty(tmp_path, monkeypatch):
    """Install the plugin in tests/thirdparty_plugin as a distribution (a .dist-info with its entry points,
    taken from its own pyproject.toml), so importlib.metadata finds it like any installed package."""
    meta = tomllib.loads((PLUGIN_DIR / "pyproject.toml").read_text())["project"]
    dist = tmp_path / f"{meta['name'].replace('-', '_')}-{meta['version']}.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {meta['name']}\nVersion: {meta['version']}\n")
    eps = meta["entry-points"]["squeezelab"]
    (dist / "entry_points.txt").write_text("[squeezelab]\n" + "".join(f"{k} = {v}\n" for k, v in eps.items()))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(PLUGIN_DIR))
    importlib.invalidate_caches()
    return tmp_path


def test_own_components_come_from_our_entry_points():
    reg = Registry(plugin_manager())
    specs = {(s.kind, s.name): s for s in reg.all()}
    for key in [("flow_solver", "lbm-d3q19"), ("collision", "bgk"), ("collision", "trt"), ("geometry", "channel"),
                ("geometry", "slab"), ("geometry", "duct"), ("geometry", "periodic-box")]:
        assert key in specs and specs[key].provider == "squeezelab"
    assert "lbm" in reg.benchmarks


def test_no_components_without_entry_points():
    assert Registry(plugin_manager(load_entry_points=False)).all() == []


def test_thirdparty_plugin_is_discovered_and_selectable(installed_thirdparty, make_sim):
    reg = Registry(plugin_manager())
    spec = reg.get("collision", "trt-fixed-minus")
    assert spec.provider == "squeezelab-extra-collision"
    scene = {"components": {"flow_solver": "lbm-d3q19", "collision": "trt-fixed-minus", "geometry": "slab"},
             "collision": {"tau_minus": 0.9}}
    from core.simulation import Simulation
    sim = Simulation(load_scene(scene, reg), reg)
    solver = sim.components["flow_solver"]
    assert solver.omega_minus == pytest.approx(1 / 0.9)
    sim.run(steps=5)
    assert sim.derived()["collision"] == "trt-fixed-minus"


def test_autoload_switch_skips_thirdparty(installed_thirdparty, monkeypatch):
    monkeypatch.setenv("SQUEEZELAB_DISABLE_PLUGIN_AUTOLOAD", "1")
    reg = Registry(plugin_manager())
    assert "trt-fixed-minus" not in reg.names("collision")
    assert "trt" in reg.names("collision")


def test_two_providers_of_one_name_is_an_error():
    class A:
        @hookspecs.hookimpl
        def squeezelab_components(self):
            return [ComponentSpec(kind="collision", name="Dup", factory=lambda c, x: None)]

    class B(A):
        pass

    with pytest.raises(SceneError, match="registered twice"):
        Registry(plugin_manager(load_entry_points=False, extra_plugins=[A(), B()]))


def test_two_commands_or_scenes_of_one_name_keep_the_first_and_warn(capsys):
    from core.registry import CommandSpec

    class A:
        @hookspecs.hookimpl
        def squeezelab_commands(self):
            return [CommandSpec(name="sweep", summary="", add_arguments=print, run=print)]

    class B(A):
        pass

    reg = Registry(plugin_manager(load_entry_points=False, extra_plugins=[A(), B()]))
    assert list(reg.commands) == ["sweep"]
    assert "the command 'sweep' is registered by" in capsys.readouterr().err

    class S:
        @hookspecs.hookimpl
        def squeezelab_scenes(self):
            return {"study_squeeze": "/elsewhere/study_squeeze.toml"}

    reg = Registry(plugin_manager(extra_plugins=[S()]))       # ours is kept, the other named on stderr
    assert reg.scenes["study_squeeze"].endswith("scenes/study_squeeze.toml")
    err = capsys.readouterr().err
    assert "the scene 'study_squeeze' is registered by 'squeezelab' and again by" in err


def test_trace_switch_traces_every_hook_call(monkeypatch, capsys):
    monkeypatch.setenv("SQUEEZELAB_TRACE_PLUGINS", "1")
    Registry(plugin_manager())
    err = capsys.readouterr().err
    for hook in ("squeezelab_components", "squeezelab_commands", "squeezelab_scenes"):
        assert f"squeezelab hook {hook} of squeezelab" in err


def test_a_shipped_scene_is_found_by_name_from_any_folder(registry, tmp_path, monkeypatch):
    from core.scene import scene_file
    monkeypatch.chdir(tmp_path)
    assert scene_file("study_squeeze", registry) == Path(registry.scenes["study_squeeze"])
    assert scene_file("study_squeeze.toml", registry).is_file()
    with pytest.raises(SceneError, match="shipped scene of that name is `duct`"):
        scene_file("scenes/duct.toml", registry)
    (tmp_path / "duct.toml").write_text("# my own duct\n")
    assert scene_file("duct.toml", registry) == Path("duct.toml")        # a file of that name wins


def test_unknown_name_lists_the_available_ones(registry):
    with pytest.raises(SceneError) as e:
        registry.get("geometry", "torus")
    assert "available: channel, duct, periodic-box, slab" in str(e.value)


def test_every_hook_is_documented():
    hooks = [n for n in dir(hookspecs) if n.startswith("squeezelab_")]
    assert hooks == ["squeezelab_benchmarks", "squeezelab_commands", "squeezelab_components",
                     "squeezelab_fidelity_charts", "squeezelab_scenes"]
    for h in hooks:
        assert getattr(hookspecs, h).__doc__


def test_cli_plugins_json():
    r = subprocess.run([sys.executable, "-m", "core.cli", "plugins", "--json"], capture_output=True, text=True)
    assert r.returncode == 0
    data = json.loads(r.stdout)
    names = {(c["kind"], c["name"]) for c in data["components"]}
    assert ("collision", "trt") in names and ("flow_solver", "lbm-d3q19") in names
    assert all(c["provider"] and c["summary"] for c in data["components"])
    trt = next(c for c in data["components"] if c["name"] == "trt")       # each component's options, SI units
    assert [o["name"] for o in trt["options"]] == ["magic_parameter"] and trt["options"][0]["default"] == "0.1875"


def test_a_plugin_that_fails_to_import_is_left_out_with_a_warning(tmp_path, monkeypatch, capsys):
    """A broken third-party package (its entry point's module raises on import) is named on stderr and
    left out; squeezelab's own components are all there."""
    dist = tmp_path / "broken_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[squeezelab]\nbroken = broken_plugin_module\n")
    (tmp_path / "broken_plugin_module.py").write_text("raise RuntimeError('missing dependency foo')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    pm = plugin_manager()
    reg = Registry(pm)
    err = capsys.readouterr().err
    assert "broken-plugin" in err and "missing dependency foo" in err and "left out" in err
    assert pm.broken and "broken-plugin" in pm.broken[0]
    assert "lbm-d3q19" in reg.names("flow_solver")


def test_a_plugin_collision_with_a_bad_rate_is_blamed_on_the_collision(installed_thirdparty):
    """tau_minus = 0.4 gives omega- = 2.5: the [collision] table is named, not fluid.viscosity."""
    from core.simulation import Simulation
    reg = Registry(plugin_manager())
    scene = {"components": {"flow_solver": "lbm-d3q19", "collision": "trt-fixed-minus", "geometry": "slab"},
             "collision": {"tau_minus": 0.4}}
    with pytest.raises(SceneError, match=r"collision.*omega- = 2\.5.*\[collision\]") as e:
        Simulation(load_scene(scene, reg), reg)
    assert "viscosity" not in str(e.value)


def _fake_distribution(root: Path, dist: str, module: str, source: str, entry: str = "plugin") -> None:
    """An installed-looking third-party distribution under ``root``: its metadata, one entry point ``entry``
    of the squeezelab group pointing at ``module``, and the module's ``source``."""
    info = root / f"{dist.replace('-', '_')}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[squeezelab]\n{entry} = {module}\n")
    (root / f"{module}.py").write_text(source)


PLUGIN_HEAD = "import dataclasses\nfrom core import hookimpl\nfrom core.registry import ComponentSpec\n"


def test_a_third_party_entry_point_named_like_ours_hides_nothing(tmp_path, monkeypatch):
    """Entry point names are unique within a distribution only: a third party's `plugins = ...` was skipped
    as if it were squeezelab's own `plugins` (and, listed first, hid ours: no reporter, no protocol)."""
    _fake_distribution(tmp_path, "sq-foo", "sq_foo_plugin", PLUGIN_HEAD + (
        "@hookimpl\ndef squeezelab_components():\n"
        "    return [ComponentSpec(kind='collision', name='foo-trt', factory=lambda c, x: None)]\n"),
        entry="plugins")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    reg = Registry(plugin_manager())
    assert "foo-trt" in reg.names("collision")
    assert "squeeze" in reg.names("reporter") and "squeeze-passage" in reg.names("protocol")


@pytest.mark.parametrize("value", ["plugins.plugin", "plugins.plugin [extra]"])
def test_a_third_party_entry_point_at_our_own_module_leaves_it_ours(tmp_path, monkeypatch, capsys, value):
    """Another distribution's entry point at one of squeezelab's plugin modules, listed before ours, registered
    it as that distribution's plugin (so its errors would have been a third party's warnings); now it is left
    to squeezelab's own entry point, with a warning."""
    _fake_distribution(tmp_path, "sq-bar", "sq_bar_unused", "", entry="theirs")
    info = next(tmp_path.glob("sq_bar-*.dist-info"))
    (info / "entry_points.txt").write_text(f"[squeezelab]\ntheirs = {value}\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    pm = plugin_manager()
    import plugins.plugin as ours
    assert pm.is_registered(ours) and id(ours) not in pm.third_party
    assert pm.providers[id(ours)].lower() == "squeezelab"
    assert "sq-bar" in capsys.readouterr().err
    assert "squeeze" in Registry(pm).names("reporter")


@pytest.mark.parametrize("body, said", [
    ("@hookimpl\ndef squeezelab_components():\n    return [ComponentSpec(kind='collisions', name='x', "
     "factory=None)]\n", "its hook squeezelab_components raised ValueError: 'kind' must be in"),
    ("@dataclasses.dataclass(frozen=True)\nclass Cfg:\n    a: float = 1.0\n"
     "@hookimpl\ndef squeezelab_components():\n    return [ComponentSpec(kind='collision', name='dc-trt', "
     "factory=lambda c, x: None, config_cls=Cfg)]\n", "which is not an attrs class"),
    ("@hookimpl\ndef squeezelab_components():\n    return ComponentSpec(kind='collision', name='one', "
     "factory=lambda c, x: None)\n", "returned a ComponentSpec, not a list"),
    ("@hookimpl\ndef squeezelab_component():\n    return []\n", "implements a hook squeezelab does not have"),
], ids=["raises", "not-attrs", "not-a-list", "misspelt-hook"])
def test_a_broken_third_party_hook_is_named_and_left_out(tmp_path, body, said):
    """A third party's hook that raises, a config class that is not an attrs class, a result that is not a
    list, a misspelt hook: each broke every command with a traceback (or, the misspelling, was silent); now a
    warning names the distribution, and squeezelab's own commands and components work."""
    _fake_distribution(tmp_path, "sq-bad", "sq_bad_plugin", PLUGIN_HEAD + body)
    import os
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(Path(__file__).resolve().parents[2])]))
    r = subprocess.run([sys.executable, "-m", "core.cli", "plugins"], capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "'sq-bad'" in r.stderr and said in r.stderr
    assert "lbm-d3q19" in r.stdout and "squeeze-passage" in r.stdout


def test_a_plugin_command_named_like_ours_is_left_out_with_a_warning(tmp_path):
    """A plugin's `check` command raised argparse's conflict on every command; it is left out, and named."""
    _fake_distribution(tmp_path, "sq-cmd", "sq_cmd_plugin", PLUGIN_HEAD + (
        "from core.registry import CommandSpec\n"
        "@hookimpl\ndef squeezelab_commands():\n"
        "    return [CommandSpec(name='check', summary='mine', add_arguments=lambda p: None, run=lambda a: 0)]\n"))
    import os
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(Path(__file__).resolve().parents[2])]))
    r = subprocess.run([sys.executable, "-m", "core.cli", "check", "--help"], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "the command 'check' of the plugin 'sq-cmd' is named like squeezelab's own" in r.stderr


def test_an_in_process_plugin_with_a_broken_hook_raises_and_every_plugin_is_checked(tmp_path, monkeypatch):
    """A plugin given in-process (``extra_plugins``) is the caller's own code: a result that is not a
    ComponentSpec, or a misspelt hook, raises (a third party's is a warning); the misspelt hook of a plugin
    registered after a third party's misspelt one is found too (pluggy's check stops at the first)."""
    from core import hookimpl

    class NotASpec:
        @hookimpl
        def squeezelab_components(self):
            return ["not a spec"]

    with pytest.raises(SceneError, match="not a ComponentSpec"):
        Registry(plugin_manager(load_entry_points=False, extra_plugins=[NotASpec()]))

    class Misspelt:
        @hookimpl
        def squeezelab_scene(self):
            return {}

    _fake_distribution(tmp_path, "sq-typo", "sq_typo_plugin", PLUGIN_HEAD + (
        "@hookimpl\ndef squeezelab_component():\n    return []\n"))
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    with pytest.raises(SceneError, match="squeezelab_scene"):
        plugin_manager(extra_plugins=[Misspelt()])
