"""Scenes: TOML files in SI units, loaded into frozen attrs classes and validated.

A scene has a few core tables and one table per component kind::

    [units]        scales and discretisation (core.units.UnitSystem), SI
    [components]   which component of each kind: flow_solver = "lbm-d3q19", collision = "trt", ...
    [run]          stop conditions and warm-up (RunConfig)
    [output]       what is recorded and how often (OutputConfig)
    [fluid]        options of the chosen flow_solver (the kind's table is named "fluid")
    [<kind>]       options of the chosen component of that kind (e.g. [collision], [geometry])

A kind may list several components (``contact = ["soft-sphere-wall", "morse"]``); each then has its
own sub-table (``[contact.morse]``).

Every error names the TOML path, the value and what is allowed (core.errors.SceneError).
"""
from __future__ import annotations

import copy
import math
import tomllib
import types
import typing
from pathlib import Path

import attrs

from core.errors import FieldError, SceneError
from core.registry import DEFAULT_COMPONENTS
from core.units import SI_UNIT, UnitSystem

# --------------------------------------------------------------------------------------------------
# Field helpers: units and checks live in the field metadata, so messages and docs can show them.


def quantity(default, unit: str | None = None, doc: str = "", check=None, mid_run: bool = False,
             file: bool = False, **kw):
    """An attrs field carrying its physical quantity (a key of core.units.DIMENSIONS) and a doc.

    ``mid_run``: the setting may change when a run is resumed (``squeezelab run --resume OUT.h5 --set ...``):
    a stop condition or a failure threshold, never a parameter of the physics or of the schedule.
    ``file``: a path to a file the scene reads; a relative one is made absolute when the scene is loaded
    (``_absolute_files``), so that the stored /scene reads the same file from any folder."""
    validators = []
    if check is not None:
        validators.append(check)
    return attrs.field(default=default, validator=validators or None,
                       metadata={"quantity": unit, "doc": doc, "mid_run": mid_run, "file": file}, **kw)


def positive(instance, attribute, value):
    if not (math.isfinite(value) and value > 0):
        raise FieldError(attribute.name, value, "must be a finite number > 0")


def optional_positive(instance, attribute, value):
    """A positive number, or None (left out: the component derives it)."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise FieldError(attribute.name, value, "must be a finite number > 0 (or left out)")


def non_negative(instance, attribute, value):
    if not (math.isfinite(value) and value >= 0):
        raise FieldError(attribute.name, value, "must be a finite number >= 0")


def finite(instance, attribute, value):
    vals = value if isinstance(value, tuple) else (value,)
    if not all(math.isfinite(v) for v in vals):
        raise FieldError(attribute.name, value, "must be finite")


def in_range(lo, hi, lo_open=False, hi_open=False):
    def check(instance, attribute, value):
        ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and (
            value < hi if hi_open else value <= hi)
        if not ok:
            lb = "(" if lo_open else "["
            rb = ")" if hi_open else "]"
            raise FieldError(attribute.name, value, f"must lie in {lb}{lo}, {hi}{rb}")
    return check


def one_of(*choices):
    def check(instance, attribute, value):
        if value not in choices:
            raise FieldError(attribute.name, value, "must be one of " + ", ".join(map(repr, choices)))
    return check


# --------------------------------------------------------------------------------------------------
# Core tables.


@attrs.frozen(kw_only=True)
class WarmupConfig:
    """Warm-up of the flow without cells until steady (the study's Fig. 2)."""

    enabled: bool = quantity(True, doc="run a warm-up before the main run")
    tolerance: float = quantity(1e-6, None, "steady when |U(t) - U(t - check_interval)| <= tolerance |U(t)|",
                                check=positive)
    check_interval: float = quantity(2e-6, "time", "time between two steadiness checks", check=positive)
    max_time: float = quantity(5e-3, "time", "give up (error) after this much simulated warm-up time",
                               check=positive)


@attrs.frozen(kw_only=True)
class RunConfig:
    """Stop conditions of the main run (after the warm-up). The first one reached stops it."""

    duration: float = quantity(0.0, "time", "simulated time of the main run (0: none)", check=non_negative,
                               mid_run=True)
    steps: int = quantity(0, None, "time steps of the main run (0: none)", check=non_negative, mid_run=True)
    until_steady: bool = quantity(False, doc="stop the main run when the flow is steady")
    progress_interval: float = quantity(5.0, "wall_clock", "seconds of wall time between log lines off a terminal",
                                        check=positive, mid_run=True)
    warmup: WarmupConfig = attrs.field(factory=WarmupConfig, metadata={"doc": "warm-up settings"})
    stability_guard: str = quantity("refuse", None, "what a failed limit of the pre-run stability check does: "
                                    "'refuse' the run (squeezelab run --force overrides), or 'report' it and run "
                                    "(a bundle that takes a study's settings literally)",
                                    check=one_of("refuse", "report"))


@attrs.frozen(kw_only=True)
class OutputConfig:
    """What is written to the HDF5 file (layout in the README)."""

    series_interval: float = quantity(1e-6, "time", "simulated time between two samples of the time series",
                                      check=positive)
    fields: bool = quantity(True, doc="write the final fluid fields (/fluid)")
    flush_interval: float = quantity(30.0, "wall_clock", "wall-clock seconds between two complete (atomic) writes",
                                     check=positive)
    mesh_interval: float = quantity(0.0, "time", "simulated time between two mesh snapshots (0: only where a "
                                                 "component marks a position, e.g. the squeeze reporter's "
                                                 "x_s, x_m, x_e, x_f)", check=non_negative)
    fluid_snapshots: bool = quantity(False, doc="store the fluid velocity and density with every mesh snapshot")
    good_state_interval: float = quantity(1e-6, "time", "simulated time between two in-memory copies of the state "
                                          "that passed its checks; a failed run writes the last one", check=positive)


CORE_TABLES = {"units": UnitSystem, "run": RunConfig, "output": OutputConfig}
KIND_TABLE = {"flow_solver": "fluid"}
"""Table name of a component kind, where it is not the kind itself."""


def table_of(kind: str) -> str:
    return KIND_TABLE.get(kind, kind)


# --------------------------------------------------------------------------------------------------
# Structuring dicts into attrs classes.


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is tuple:
        args = typing.get_args(tp)
        return f"a list of {len(args)} numbers"
    if attrs.has(tp):
        return "a table"
    return str(tp)


def _convert(tp, value, path):
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(args[0], value, path)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(path, value, f"must be {_type_name(tp)}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer() and abs(value) < 2.0**53:
                return int(value)     # 1e4 is 10000; beyond 2^53 a float is no exact integer anyone typed
            raise SceneError(path, value, f"must be {_type_name(tp)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise SceneError(path, value, "must be true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise SceneError(path, value, "must be a string")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise SceneError(path, value, f"must be {_type_name(tp)}")
        return tuple(_convert(t, v, f"{path}[{i}]") for i, (t, v) in enumerate(zip(args, value)))
    if attrs.has(tp):
        if not isinstance(value, dict):
            raise SceneError(path, value, "must be a table")
        return structure(tp, value, path)
    raise TypeError(f"unsupported config field type {tp!r} at {path}")


def structure(cls, data: dict, path: str):
    """Build the attrs class ``cls`` from a TOML table; errors name ``path.field``."""
    attrs.resolve_types(cls)
    fields = {f.name: f for f in attrs.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        key = unknown[0]
        moved = getattr(cls, "MOVED", {}).get(key)      # a key that moved to another table: say where
        raise SceneError(f"{path}.{key}" if path else key, data[key],
                         (f"moved to {moved}; " if moved else "unknown key; ")
                         + "allowed: " + (", ".join(sorted(fields)) or "none"))
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(fields[name].type, value, f"{path}.{name}" if path else name)
    try:
        return cls(**kwargs)
    except FieldError as e:
        full = f"{path}.{e.field}" if path else e.field
        raise SceneError(full, e.value, e.allowed) from None
    except ValueError as e:  # validators of foreign classes (UnitSystem)
        raise SceneError(path, data, str(e)) from None


def describe(cls) -> list[tuple[str, str, str, str]]:
    """(field, default, unit, doc) rows of a config class, for docs and `squeezelab plugins`."""
    attrs.resolve_types(cls)
    rows = []
    for f in attrs.fields(cls):
        q = f.metadata.get("quantity")
        default = f.default.factory() if isinstance(f.default, attrs.Factory) else f.default
        rows.append((f.name, repr(default), SI_UNIT.get(q, "") if q else "", f.metadata.get("doc", "")))
    return rows


# --------------------------------------------------------------------------------------------------
# The scene.


@attrs.frozen(kw_only=True)
class Scene:
    """A validated scene: core tables, the chosen components and their configs (all SI)."""

    units: UnitSystem
    run: RunConfig
    output: OutputConfig
    components: dict = attrs.field(eq=False)
    """kind -> component name (normalised), or a tuple of names where a kind lists several."""
    configs: dict = attrs.field(eq=False)
    """kind -> config object of that component (a dict name -> config where a kind lists several)."""
    source: str = ""
    """The scene as TOML text (after --set overrides), stored in every output file."""
    raw: dict = attrs.field(factory=dict, eq=False)
    fidelity: object = attrs.field(default=None, eq=False)
    """core.fidelity.FidelityConfig: 'as-given', or 'auto' with the chart setting it chose (``chosen``)."""


def _settings(scene: Scene):
    """``(toml path, attrs field or None, value)`` of every leaf setting of a scene (core tables and
    component configs, nested tables followed; the chosen components as ``components.<kind>``)."""
    def walk(obj, path):
        for f in attrs.fields(type(obj)):
            value = getattr(obj, f.name)
            if attrs.has(type(value)):
                yield from walk(value, f"{path}.{f.name}")
            else:
                yield f"{path}.{f.name}", f, value
    for kind, name in scene.components.items():
        yield f"components.{kind}", None, name
    for key, value in (scene.raw.get("fidelity") or {}).items():      # [fidelity]: as given (never mid-run)
        yield f"fidelity.{key}", None, value
    for table in CORE_TABLES:
        yield from walk(getattr(scene, table), table)
    for kind, config in scene.configs.items():
        for sub, cfg in (config.items() if isinstance(config, dict) else [("", config)]):
            path = table_of(kind) + (f".{sub}" if sub else "")
            if cfg is None:
                continue
            yield from walk(cfg, path)


def changed_settings(before: Scene, after: Scene) -> list[tuple[str, bool, object, object]]:
    """``(path, may change mid-run, value before, value after)`` of each setting that differs between two
    scenes (defaults included): what ``run --resume --set`` would change."""
    old = {p: v for p, _, v in _settings(before)}
    out = []
    for path, field, value in _settings(after):
        if path not in old or old[path] != value:
            out.append((path, bool(field is not None and field.metadata.get("mid_run")), old.get(path), value))
    return out


def mid_run_settings(scene: Scene) -> list[str]:
    """The TOML paths of a scene's settings that may change when its run is resumed."""
    return [p for p, f, _ in _settings(scene) if f is not None and f.metadata.get("mid_run")]


def _override_keys(path: str, value) -> list[str]:
    """The keys of an override's dotted TOML path, read as TOML reads them (``"fluid".density`` and
    ``contact."soft-sphere-wall".cutoff`` name the same keys as without the quotes)."""
    try:
        node = tomllib.loads(f"{path} = 0")
    except tomllib.TOMLDecodeError:
        node = None
    keys = []
    while isinstance(node, dict) and len(node) == 1:
        (key, node), = node.items()
        keys.append(key)
    if node != 0 or not keys:
        raise SceneError(path, value, "the path must be dotted TOML keys, e.g. fluid.viscosity")
    if any("." in k for k in keys):
        raise SceneError(path, value, "no key of a scene holds a dot: write the path's keys without quotes "
                                      "around the dots, e.g. fluid.viscosity")
    return keys


UNSET_PREFIX = "~"
"""An override ``~PATH`` (``--unset PATH``) removes the key or table at PATH from the scene."""


class _Removed:
    """The value of a ``~PATH`` override (``REMOVE``): the entry is taken out of the scene."""

    def __repr__(self):
        return "REMOVE"


REMOVE = _Removed()


def parse_override(text: str) -> tuple[str, object]:
    """``PATH=VALUE`` -> (path, value); VALUE is read as a TOML value, else taken as a string. The path comes
    back as its keys joined by dots (quotes around a key dropped, as TOML reads them). ``~PATH`` (what
    ``--unset PATH`` passes) -> (path, REMOVE)."""
    if text.startswith(UNSET_PREFIX):
        path = text[len(UNSET_PREFIX):].strip()
        bad = SceneError("--unset", path, "give the dotted TOML path of the key or table to remove, e.g. "
                                          "--unset membrane_model.nucleus")
        if not path or "=" in path:
            raise bad
        try:
            return ".".join(_override_keys(path, "--unset")), REMOVE
        except SceneError:
            raise bad from None
    if "=" not in text:
        raise SceneError(text, text, "an override must read PATH=VALUE, e.g. geometry.constriction_width=4.8e-6")
    path, val = text.split("=", 1)
    path = path.strip()
    if not path:
        raise SceneError(path, val, "the path must be dotted TOML keys, e.g. fluid.viscosity")
    path = ".".join(_override_keys(path, val.strip()))
    try:
        value = tomllib.loads(f"v = {val}")["v"]
    except tomllib.TOMLDecodeError:
        value = val.strip()
    return path, value


def override_paths(text: str) -> list[str]:
    """The dotted paths a ``PATH=VALUE`` override sets: PATH, or for an inline table (which merges key by key,
    ``_merge_table``) the paths of its leaves (``fluid={density=1}`` sets ``fluid.density`` only)."""
    path, value = parse_override(text)
    if value is REMOVE:
        return [path]

    def leaves(prefix, v):
        if isinstance(v, dict) and v:
            return [p for k, w in v.items() for p in leaves(f"{prefix}.{k}", w)]
        return [prefix]
    return leaves(path, value)


def set_path(raw: dict, path: str, value):
    """Set the dotted TOML ``path`` of a scene dict in place (tables created as needed); ``None`` removes
    the entry. Sweeps and charts describe their settings as such changes."""
    *head, last = path.split(".")
    node = raw
    for k in head:
        node = node.setdefault(k, {})
    if value is None:
        node.pop(last, None)
    else:
        node[last] = value


def get_path(raw: dict, path: str):
    """The value at the dotted TOML ``path`` of a scene dict, None where it is not given (``set_path``'s read)."""
    node = raw
    for k in path.split("."):
        if not isinstance(node, dict) or k not in node:
            return None
        node = node[k]
    return node


def _merge_table(node: dict, key: str, value, path: str) -> None:
    """``node[key] = value``, where an inline table given for an existing table sets its keys one by one
    (``--set 'fluid={density=1}'`` changes the density and keeps the viscosity) instead of replacing it."""
    old = node.get(key)
    if isinstance(value, dict) and isinstance(old, dict):
        if not value:
            raise SceneError(path, value, "an empty inline table sets nothing (an inline table merges its keys into "
                                          f"the table): give the keys to change, e.g. --set '{path}={{KEY = VALUE}}'")
        for k, v in value.items():
            _merge_table(old, k, v, f"{path}.{k}")
        return
    if isinstance(old, dict) and not isinstance(value, dict):
        raise SceneError(path, value, "is a table in the scene: give its keys (e.g. "
                                      f"--set {path}.{next(iter(old), 'KEY')}=...) or an inline table {{...}}")
    node[key] = copy.deepcopy(value)


def apply_overrides(raw: dict, overrides: list[str]) -> dict:
    """The scene dict with ``PATH=VALUE`` overrides applied in order (``parse_override``); an inline table
    merges into the table it names (``_merge_table``); ``~PATH`` removes the entry at PATH, which must be
    there."""
    raw = copy.deepcopy(raw)
    for text in overrides:
        path, value = parse_override(text)
        node = raw
        keys = path.split(".")
        if value is REMOVE:
            depth = 0                                    # down the tables of the path the scene has
            while depth < len(keys) - 1 and isinstance(node.get(keys[depth]), dict):
                node, depth = node[keys[depth]], depth + 1
            if depth < len(keys) - 1 or keys[-1] not in node:
                where = ".".join(keys[:depth]) or "the scene"
                there = f"; {where} has: {', '.join(sorted(node))}" if node else ""
                raise SceneError("--unset", path, "the scene has no such key or table to remove (a default cannot "
                                                  f"be removed: set a value instead){there}")
            del node[keys[-1]]
            continue
        for k in keys[:-1]:
            nxt = node.setdefault(k, {})
            if not isinstance(nxt, dict):
                raise SceneError(path, value, f"{k} is not a table")
            node = nxt
        _merge_table(node, keys[-1], value, path)
    return raw


def add_override_arguments(parser, what: str = "") -> None:
    """``--set PATH=VALUE`` and ``--unset PATH`` on a command line, both into ``args.set`` in the order given
    (an ``--unset`` enters as ``~PATH``, ``parse_override``)."""
    parser.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                        help=what or "override a scene value by its TOML path, e.g. "
                                     "--set geometry.constriction_width=4.8e-6")
    parser.add_argument("--unset", action="append", dest="set", metavar="PATH", type=lambda p: UNSET_PREFIX + p,
                        help="remove a key or table from the scene, e.g. --unset membrane_model.nucleus")


def dump_toml(data: dict) -> str:
    """The scene dict as TOML text (tomli-w: strings with newlines or quotes, odd keys and inf are written so
    that tomllib reads back the same dict)."""
    import tomli_w
    return tomli_w.dumps(data)


def scene_file(source: str | Path, registry=None) -> Path:
    """The scene file a user named: a path, or (where no such file exists) the name of a scene a plugin ships
    (hook ``squeezelab_scenes``: ``study_squeeze`` or ``study_squeeze.toml``), from any folder or a wheel."""
    p = Path(source)
    shipped = getattr(registry, "scenes", {})
    if p.exists() or not shipped:
        return p
    name = p.stem if p.suffix == ".toml" else p.name
    if len(p.parts) == 1 and name in shipped:
        return Path(shipped[name])
    hint = (f"; the shipped scene of that name is `{name}`" if name in shipped else "")
    raise SceneError("scene", str(source), f"file not found{hint} (shipped scenes: {', '.join(sorted(shipped))})")


def read_toml(path: str | Path) -> dict:
    p = Path(path)
    if not p.exists():
        raise SceneError("scene", str(path), "file not found")
    if p.is_dir():
        raise SceneError("scene", str(path), "is a folder: give a TOML file, e.g. scenes/channel.toml")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise SceneError("scene", str(path), f"is not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise SceneError("scene", str(path), f"is not UTF-8 text (TOML files are UTF-8; byte {e.start} is "
                                             f"0x{e.object[e.start]:02x})") from None
    except OSError as e:
        raise SceneError("scene", str(path), f"cannot be read: {e.strerror}") from None


def load_scene(source: str | Path | dict, registry, overrides: list[str] | None = None) -> Scene:
    """Load and validate a scene from a TOML file (or an already parsed dict).

    Component tables are validated against the config class of the component the scene picks
    (defaults filled in from what each component requires).
    """
    if not isinstance(source, dict):
        source = scene_file(source, registry)
    raw = read_toml(source) if not isinstance(source, dict) else copy.deepcopy(source)
    raw = apply_overrides(raw, overrides or [])
    base = None if isinstance(source, dict) else Path(source).resolve().parent
    overridden = [p for t in overrides or [] for p in override_paths(t)]
    if "fidelity" in raw:                 # [fidelity] mode = "auto": the chart's setting (core/fidelity.py)
        from core.fidelity import resolve, structure_fidelity
        raw = resolve(raw, registry, base, keep=overridden)
        fidelity = structure_fidelity(raw["fidelity"])
    else:
        from core.fidelity import FidelityConfig
        fidelity = FidelityConfig()
    known_kinds = registry.kinds()
    chosen = raw.get("components", {})
    if not isinstance(chosen, dict):
        raise SceneError("components", chosen, "must be a table of kind = name")
    if not chosen:
        raise SceneError("components", chosen, "names no component, so the scene would build and run nothing: "
                                               "name at least a flow_solver, e.g. [components] flow_solver = "
                                               "\"lbm-d3q19\" (scenes/channel.toml)")
    components: dict = {}
    for kind, name in chosen.items():
        if kind not in known_kinds:
            raise SceneError(f"components.{kind}", name,
                             "unknown component kind; known: " + ", ".join(sorted(known_kinds)))
        names = name if isinstance(name, list) else [name]
        if not names or not all(isinstance(n, str) for n in names):
            raise SceneError(f"components.{kind}", name, "must be a component name or a list of names")
        specs = [registry.get(kind, n, path=f"components.{kind}").name for n in names]
        if len(set(specs)) != len(specs):
            raise SceneError(f"components.{kind}", name, "names a component twice")
        components[kind] = tuple(specs) if isinstance(name, list) else specs[0]

    def names_of(kind):
        v = components[kind]
        return v if isinstance(v, tuple) else (v,)

    # Fill in what the chosen components require, with each requirer's default.
    changed = True
    while changed:
        changed = False
        for kind in list(components):
            for name in names_of(kind):
                for req_kind, default in registry.get(kind, name).requires.items():
                    if req_kind not in components:
                        components[req_kind] = registry.get(req_kind, default, path=f"components.{req_kind}").name
                        changed = True
    for kind, default in DEFAULT_COMPONENTS.items():
        if kind not in components and kind in known_kinds and default in registry.names(kind):
            components[kind] = default
    table_kinds = {table_of(k): k for k in components}
    allowed_top = set(CORE_TABLES) | {"components", "fidelity"} | set(table_kinds)
    for key in raw:
        if key not in allowed_top:
            all_tables = sorted(set(CORE_TABLES) | {"components", "fidelity"} | {table_of(k) for k in known_kinds})
            if key in {table_of(k) for k in known_kinds}:
                raise SceneError(key, raw[key], "configures no component of this scene; name one in [components]")
            raise SceneError(key, raw[key], "unknown table; allowed: " + ", ".join(all_tables))
    core = {}
    for name, cls in CORE_TABLES.items():
        table = raw.get(name, {})
        if not isinstance(table, dict):
            raise SceneError(name, table, "must be a table")
        core[name] = structure(cls, table, name)

    def config_of(kind, name, table, path):
        spec = registry.get(kind, name)
        if not isinstance(table, dict):
            raise SceneError(path, table, "must be a table")
        if spec.config_cls is None:
            if table:
                raise SceneError(path, table, f"component {name!r} takes no options")
            return None
        return structure(spec.config_cls, table, path)

    configs = {}
    for kind, chosen_names in components.items():
        t = table_of(kind)
        table = raw.get(t, {})
        if isinstance(chosen_names, tuple):
            # several components of one kind: one sub-table per name, [contact.<name>]
            if not isinstance(table, dict):
                raise SceneError(t, table, "must be a table of one sub-table per component")
            extra = sorted(set(table) - set(chosen_names))
            if extra:
                raise SceneError(f"{t}.{extra[0]}", table[extra[0]],
                                 "configures no component of this scene; the components are: "
                                 + ", ".join(chosen_names))
            configs[kind] = {n: config_of(kind, n, table.get(n, {}), f"{t}.{n}") for n in chosen_names}
        else:
            configs[kind] = config_of(kind, chosen_names, table, t)
    full = dict(raw)
    full["components"] = {k: list(v) if isinstance(v, tuple) else v for k, v in components.items()}
    scene = Scene(units=core["units"], run=core["run"], output=core["output"], components=components,
                  configs=configs, source=dump_toml(full), raw=full, fidelity=fidelity)
    absolute = _absolute_files(scene, base, set(overridden))
    if absolute:
        for path, value in absolute.items():
            set_path(full, path, value)
        return load_scene(full, registry)
    return scene


def _absolute_files(scene: Scene, base: Path | None, overridden: set) -> dict:
    """path -> absolute path of each relative file setting (``quantity(..., file=True)``, e.g. a mesh_file).
    A path written in the scene file is read from the scene file's folder where the file is there, else from
    the working folder (as before); one given with --set, or in a scene built as a dict, from the working
    folder. Before, every relative path was read from the working folder when the run started, so `run
    --resume` (or a re-run of the stored /scene) from another folder could not find the mesh."""
    out = {}
    for path, field, value in _settings(scene):
        if field is None or not field.metadata.get("file") or not isinstance(value, str) or not value:
            continue
        p = Path(value).expanduser()
        if p.is_absolute():
            continue
        if base is not None and path not in overridden and (base / p).exists():
            out[path] = str((base / p).resolve())
        else:
            out[path] = str(p.resolve())
    return out
