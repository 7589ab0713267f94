"""HDF5 output (h5py) with an XDMF sidecar for ParaView.

Layout (all SI; every dataset has a ``unit`` attribute)::

    /                     attributes: scene-derived numbers (relaxation_time, max_lattice_mach,
                          reynolds_number, grid_shape, steps, wall_time, status, ...)
    /scene                the full scene as TOML text (after --set overrides)
    /fluid/velocity       [nx, ny, nz, 3] m/s
    /fluid/density        [nx, ny, nz] kg/m^3
    /fluid/solid          [nx, ny, nz] bool
    /series/time          [n] s
    /series/<name>        [n] in the unit of its attribute
    /meshes/time          [k] s, one entry per mesh snapshot
    /meshes/label         [k] what triggered it ("" for the regular interval, "x_s", "x_m", ...)
    /meshes/<m>/triangles [t, 3] vertex indices (the mesh of membrane m does not change)
    /meshes/<m>/positions [k, n, 3] m
    /meshes/<m>/<field>   [k, t] per-triangle data (areal_strain, ...)
    /meshes/fluid_velocity [k, nx, ny, nz, 3] m/s (only with output.fluid_snapshots)
    /meshes/fluid_density  [k, nx, ny, nz] kg/m^3 (only with output.fluid_snapshots; the pressure is
                          c_s^2 (rho - rho_0), c_s^2 = dx^2 / (3 dt^2))

    /<group>/<name>       arrays a component returns from ``datasets()`` (e.g. /loading/time)
    /checkpoint           the complete state to resume from (core.checkpoint trees; absent once finished)

``OUT.meshes.xmf`` lists the mesh snapshots as a time series that ParaView plays as an animation.

Writes are atomic: the whole file is written to ``OUT.h5.tmp`` and renamed over ``OUT.h5``, so an
interrupted run always leaves the last complete file (its ``status`` attribute says ``running``,
``interrupted``, ``failed`` or ``finished``).
"""
from __future__ import annotations

import atexit
import errno
import math
import os
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from core.units import SI_UNIT


class SeriesRecorder:
    """Samples every observable of the simulation (a reporter: it never changes state)."""

    def __init__(self, sim, interval_steps: int):
        self.sim = sim
        self.interval = max(1, int(interval_steps))
        self.observables = sim.observables()
        self.time: list[float] = []
        self.values: dict[str, list[float]] = {k: [] for k in self.observables}

    def truncate(self, time: float):
        """Forget the samples after ``time`` (a run rewound to an earlier state)."""
        keep = sum(1 for t in self.time if t <= time)
        del self.time[keep:]
        for v in self.values.values():
            del v[keep:]

    def sample(self, sim=None):
        """Append the observables now; a second sample at the time of the last one replaces it (a rewound run whose
        flow was changed and warmed up again records the state it goes on from, not the one it left)."""
        units = self.sim.units
        again = bool(self.time) and self.time[-1] == self.sim.time
        if not again:
            self.time.append(self.sim.time)
        for name, obs in self.observables.items():
            value = float(units.from_lattice(obs.value(), obs.quantity))
            if again:
                self.values[name][-1] = value
            else:
                self.values[name].append(value)

    def units_of(self, name: str) -> str:
        return SI_UNIT[self.observables[name].quantity]

    def load(self, group, n: int):
        """Take the first ``n`` samples of an output file's /series (a resumed run). A series the file does not
        have (written by a squeezelab before it existed) is NaN up to the resume, with a warning."""
        self.time = group["time"][:n].tolist()
        missing = [name for name in self.values if name not in group]
        for name in self.values:
            self.values[name] = group[name][:n].tolist() if name in group else [math.nan] * len(self.time)
        if missing:
            print(f"warning: the file has no /series/{', /series/'.join(missing)} (written by an earlier squeezelab): "
                  f"NaN in its first {len(self.time)} samples, recorded from the resume on", file=sys.stderr)


class MeshRecorder:
    """Snapshots of every membrane mesh (components with ``meshes()``), at an interval and whenever a
    component marks a position (``sim.notify("mark", label=...)``, e.g. the squeeze reporter at x_s)."""

    def __init__(self, sim, interval_steps: int, fluid: bool = False):
        self.sim = sim
        self.interval = max(1, int(interval_steps))
        self.sources = [c for c in sim.all_components() if hasattr(c, "meshes")]
        self.extra = [c for c in sim.all_components() if hasattr(c, "mesh_cell_data")]
        self.fluid = [f for f in self.FLUID_FIELDS if fluid and f in sim.fields()]
        self.time: list[float] = []
        self.label: list[str] = []
        self.frames: list[dict] = []
        self.triangles: dict = {}
        self.units: dict = {}
        self.fluid_frames: list = []     # one {field: array} per snapshot

    FLUID_FIELDS = {"velocity": "m/s", "density": "kg/m^3"}
    """The fluid fields a snapshot keeps with output.fluid_snapshots, and their units."""

    def __bool__(self):
        return bool(self.sources)

    def sample(self, sim=None, label: str = ""):
        frame = {}
        for src in self.sources:
            for name, mesh in src.meshes().items():
                self.triangles[name] = mesh["triangles"]
                frame[name] = {"positions": np.array(mesh["positions"], dtype=np.float64)}
                for key, (values, unit) in mesh.get("cell_data", {}).items():
                    frame[name][key] = np.array(values, dtype=np.float64)
                    self.units[key] = unit
        for src in self.extra:       # per-triangle data from other components (e.g. the pore area)
            for name, data in src.mesh_cell_data().items():
                for key, (values, unit) in data.items():
                    frame.setdefault(name, {})[key] = np.array(values, dtype=np.float64)
                    self.units[key] = unit
        fluid = {}
        if self.fluid:
            fields = self.sim.fields()
            fluid = {f: np.asarray(fields[f].value(), dtype=np.float32) for f in self.fluid}
        if self.time and self.time[-1] == self.sim.time:
            # a mark on a regular sample: one snapshot, labelled. It holds the state now: the same within one
            # step's reporters, and after a rewind the state the run goes on from (the x_0 of a passage run again
            # at a rescaled force), not the one it left
            self.label[-1] = self.label[-1] or label
            self.frames[-1] = frame
            if self.fluid:
                self.fluid_frames[-1] = fluid
            return
        self.time.append(self.sim.time)
        self.label.append(label)
        self.frames.append(frame)
        if self.fluid:
            self.fluid_frames.append(fluid)

    def truncate(self, time: float):
        """Forget the snapshots after ``time`` (a run rewound to an earlier state)."""
        keep = sum(1 for t in self.time if t <= time)
        del self.time[keep:], self.label[keep:], self.frames[keep:], self.fluid_frames[keep:]

    def layout(self) -> dict:
        """membrane -> its per-snapshot arrays, in order (what ``load`` needs besides the file)."""
        return {name: list(frame) for name, frame in self.frames[0].items()} if self.frames else {}

    def load(self, group, n: int, layout: dict):
        """Take the first ``n`` snapshots of an output file's /meshes (a resumed run)."""
        if group is None or n == 0:
            return
        self.time = group["time"][:n].tolist()
        self.label = list(group["label"].asstr()[:n])
        self.frames = [{} for _ in range(n)]
        for name, keys in layout.items():
            m = group[name]
            self.triangles[name] = m["triangles"][()]
            for key in keys:
                data = m[key][:n]
                if key != "positions":
                    self.units[key] = m[key].attrs["unit"]
                for frame, values in zip(self.frames, data):
                    frame.setdefault(name, {})[key] = values
        stored = [f for f in self.fluid if "fluid_" + f in group]
        if stored != self.fluid:
            # the snapshots so far hold other fluid fields (a file written before the density was stored, or
            # without output.fluid_snapshots): the resumed run keeps to those, so that every fluid dataset has
            # one entry per snapshot
            from core import console
            dropped = [f for f in self.fluid if f not in stored]
            console.warn(f"the resumed output's mesh snapshots hold no fluid {' or '.join(dropped)}: the new "
                         f"snapshots do not store {'it' if len(dropped) == 1 else 'them'} either")
            self.fluid = stored
        if stored:
            data = {f: group["fluid_" + f][:n] for f in stored}
            self.fluid_frames = [{f: data[f][i] for f in stored} for i in range(n)]

    def write(self, h5):
        if not self.time:
            return
        g = h5.create_group("meshes")
        g.create_dataset("time", data=np.asarray(self.time)).attrs["unit"] = "s"
        g.create_dataset("label", data=np.asarray(self.label, dtype=object), dtype=h5py.string_dtype())
        for name, tri in self.triangles.items():
            m = g.create_group(name)
            m.create_dataset("triangles", data=np.asarray(tri, dtype=np.int64))
            pos = m.create_dataset("positions", data=np.stack([f[name]["positions"] for f in self.frames]),
                                   compression="gzip", compression_opts=1)
            pos.attrs["unit"] = "m"
            for key in self.frames[0][name]:
                if key != "positions":
                    d = m.create_dataset(key, data=np.stack([f[name][key] for f in self.frames]),
                                         compression="gzip", compression_opts=1)
                    d.attrs["unit"] = self.units.get(key, "1")
        for field in (self.fluid_frames[0] if self.fluid_frames else {}):
            d = g.create_dataset("fluid_" + field, data=np.stack([f[field] for f in self.fluid_frames]),
                                 compression="gzip", compression_opts=1)
            d.attrs["unit"] = self.FLUID_FIELDS[field]


def sidecars(h5_path) -> list[Path]:
    """The XDMF files written beside an output file: OUT.xmf (the fields) and OUT.meshes.xmf (the meshes)."""
    h5_path = Path(h5_path)
    return [h5_path.with_suffix(".xmf"), h5_path.with_name(h5_path.stem + ".meshes.xmf")]


_LOCKS: dict[str, int] = {}
"""Output files this process writes: resolved path -> file descriptor of its held ``OUT.h5.lock``."""


def lock_output(h5_path) -> None:
    """Hold an exclusive lock on an output file for as long as this process writes it (``OUT.h5.lock``, an
    advisory ``flock`` that the kernel drops when the process ends, ``kill -9`` included), so that a second
    run given the same ``-o`` is refused instead of both rewriting one file. Re-entrant within a process.
    Where there is no flock (Windows) or the file system does not lock (some network mounts), a warning
    says so and the run goes on unprotected."""
    from core.errors import SceneError
    key = str(Path(h5_path).resolve())
    if key in _LOCKS:
        return
    Path(key).parent.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:                   # Windows: no flock
        print(f"warning: no file locking on this system: a second run writing {h5_path} would not be refused",
              file=sys.stderr)
        _LOCKS[key] = -1                  # said once per file
        return
    for _ in range(5):                    # the lock file may be removed (released) between open and flock
        fd = os.open(key + ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "a process"
                os.close(fd)
                raise SceneError("output", str(h5_path), f"is being written by another squeezelab run ({holder}): "
                                                         "let it finish (or stop it), or write elsewhere (-o)") from None
            os.close(fd)
            print(f"warning: {key}.lock cannot be locked ({e.strerror}): a second run writing {h5_path} would "
                  "not be refused", file=sys.stderr)
            return
        try:
            same = os.fstat(fd).st_ino == os.stat(key + ".lock").st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)                      # we locked a lock file its last holder had just removed: again
    else:
        raise SceneError("-o", str(h5_path), "its lock file keeps changing: another run is starting on it")
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"pid {os.getpid()} on {os.uname().nodename}, since {time.strftime('%Y-%m-%d %H:%M:%S')}".encode(), 0)
    _LOCKS[key] = fd


def release_output(h5_path) -> None:
    """Drop the lock of ``lock_output`` (and its lock file)."""
    key = str(Path(h5_path).resolve())
    fd = _LOCKS.pop(key, None)
    if fd is not None and fd >= 0:
        try:
            os.unlink(key + ".lock")
        except OSError:
            pass
        os.close(fd)


@atexit.register
def _release_all():
    for key in list(_LOCKS):
        release_output(key)


def _write_sidecar(xmf: Path, text: str):
    tmp = xmf.with_name(xmf.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, xmf)


def write_mesh_xdmf(h5_path: Path, recorder: MeshRecorder):
    """XDMF sidecar ``OUT.meshes.xmf``: one temporal collection, each step a spatial collection of the
    membranes (positions from a hyperslab of /meshes/<m>/positions, per-triangle data as cell attributes)."""
    if not recorder.time:
        return
    name = h5_path.name
    k = len(recorder.time)
    steps = []
    for i, t in enumerate(recorder.time):
        grids = []
        for m, tri in recorder.triangles.items():
            nv = recorder.frames[i][m]["positions"].shape[0]
            nt = len(tri)
            attrs_xml = "".join(
                f"""
     <Attribute Name="{key} [{recorder.units.get(key, '1')}]" AttributeType="Scalar" Center="Cell">
      <DataItem ItemType="HyperSlab" Dimensions="{nt}" Type="HyperSlab">
       <DataItem Dimensions="3 2" Format="XML">{i} 0 1 1 1 {nt}</DataItem>
       <DataItem Dimensions="{k} {nt}" NumberType="Float" Precision="8" Format="HDF">{name}:/meshes/{m}/{key}</DataItem>
      </DataItem>
     </Attribute>""" for key in recorder.frames[i][m] if key != "positions")
            # the fluid sidecar's frame (write_xdmf): our (z, y, x) as the reader's (X, Y, Z)
            columns = "".join(f"""
       <DataItem ItemType="HyperSlab" Dimensions="{nv}" Type="HyperSlab">
        <DataItem Dimensions="3 3" Format="XML">{i} 0 {c} 1 1 1 1 {nv} 1</DataItem>
        <DataItem Dimensions="{k} {nv} 3" NumberType="Float" Precision="8" Format="HDF">{name}:/meshes/{m}/positions</DataItem>
       </DataItem>""" for c in (2, 1, 0))
            grids.append(f"""
    <Grid Name="{m}" GridType="Uniform">
     <Topology TopologyType="Triangle" NumberOfElements="{nt}">
      <DataItem Dimensions="{nt} 3" NumberType="Int" Precision="8" Format="HDF">{name}:/meshes/{m}/triangles</DataItem>
     </Topology>
     <Geometry GeometryType="XYZ">
      <DataItem ItemType="Function" Function="JOIN($0, $1, $2)" Dimensions="{nv} 3">{columns}
      </DataItem>
     </Geometry>{attrs_xml}
    </Grid>""")
        steps.append(f"""
   <Grid Name="t{i}" GridType="Collection" CollectionType="Spatial">
    <Time Value="{t:.9g}"/>{''.join(grids)}
   </Grid>""")
    text = f"""<?xml version="1.0" ?>
<Xdmf Version="3.0">
 <Domain>
  <Grid Name="membranes" GridType="Collection" CollectionType="Temporal">{''.join(steps)}
  </Grid>
 </Domain>
</Xdmf>
"""
    _write_sidecar(sidecars(h5_path)[1], text)


def _attr_value(v):
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    if isinstance(v, (int, float, str, np.integer, np.floating, np.ndarray)):
        return v
    return str(v)


def write_xdmf(h5_path: Path, shape, spacing: float, origin, time_value: float):
    """XDMF sidecar so ParaView opens /fluid directly.

    XDMF lists structured dimensions slowest-first; our arrays are [nx, ny, nz] (x slowest), so the
    topology is declared as (nx, ny, nz) with origin and spacing in the same order, and a reader puts our
    x along its third axis (VTK's XDMF reader: our x is its Z). The velocity is therefore given in that
    frame, its components joined as (u_z, u_y, u_x), and the membranes' sidecar (``write_mesh_xdmf``) puts
    the positions in it too (z, y, x): fluid and membranes overlay, with the vectors along the flow. The
    frame is the physical one with x and z swapped (a mirror image). tests/system/test_cli_output.py reads
    both sidecars with VTK's reader where VTK is installed.
    """
    nx, ny, nz = (int(s) for s in shape)
    name = h5_path.name
    dims = f"{nx} {ny} {nz}"
    components = "".join(f"""
     <DataItem ItemType="HyperSlab" Dimensions="{dims}" Type="HyperSlab">
      <DataItem Dimensions="3 4" Format="XML">0 0 0 {c} 1 1 1 1 {nx} {ny} {nz} 1</DataItem>
      <DataItem Dimensions="{dims} 3" NumberType="Float" Precision="8" Format="HDF">{name}:/fluid/velocity</DataItem>
     </DataItem>""" for c in range(3))
    text = f"""<?xml version="1.0" ?>
<Xdmf Version="3.0">
 <Domain>
  <Grid Name="fluid" GridType="Uniform">
   <Time Value="{time_value:.9g}"/>
   <Topology TopologyType="3DCoRectMesh" Dimensions="{dims}"/>
   <Geometry GeometryType="ORIGIN_DXDYDZ">
    <DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">{origin[0]:.9g} {origin[1]:.9g} {origin[2]:.9g}</DataItem>
    <DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">{spacing:.9g} {spacing:.9g} {spacing:.9g}</DataItem>
   </Geometry>
   <Attribute Name="velocity [m/s]" AttributeType="Vector" Center="Node">
    <DataItem ItemType="Function" Function="JOIN($2, $1, $0)" Dimensions="{dims} 3">{components}
    </DataItem>
   </Attribute>
   <Attribute Name="density [kg/m^3]" AttributeType="Scalar" Center="Node">
    <DataItem Dimensions="{dims}" NumberType="Float" Precision="8" Format="HDF">{name}:/fluid/density</DataItem>
   </Attribute>
   <Attribute Name="solid" AttributeType="Scalar" Center="Node">
    <DataItem Dimensions="{dims}" NumberType="UChar" Precision="1" Format="HDF">{name}:/fluid/solid</DataItem>
   </Attribute>
  </Grid>
 </Domain>
</Xdmf>
"""
    _write_sidecar(sidecars(h5_path)[0], text)


def _drop_stale_sidecar(h5_path: Path) -> None:
    """An OUT.xmf of this file's fields where the file now holds none (``output.fields = false``, a file
    written before that setting was read and resumed in place): it would point ParaView at a /fluid that is
    gone. Only a sidecar that names this file is removed."""
    xmf = h5_path.with_suffix(".xmf")
    try:
        if xmf.is_file() and f"{h5_path.name}:/fluid" in xmf.read_text(errors="replace"):
            xmf.unlink()
    except OSError:
        pass


def _unstorable_state(sim, text: str):
    """The error for a component's snapshot() that a checkpoint cannot store (``text``: core.checkpoint's, with
    the path ``.../components/#i/...``): a SceneError naming the component, else a TypeError saying so."""
    import re

    from core.errors import SceneError
    found = re.search(r"/components/#(\d+)", text)
    if found is None:
        return TypeError(f"the run's checkpoint cannot be stored: {text}")
    kind, name, comp = sim.component_at(int(found.group(1)))
    return SceneError(f"components.{kind}", name,
                      f"its state (a {type(comp).__qualname__}'s snapshot()) cannot go into a checkpoint: {text}; "
                      "a snapshot holds dicts, lists and tuples of numbers, strings, None and numpy arrays")


class OutputFile:
    """Everything a run writes, rewritten atomically at each flush."""

    def __init__(self, path: str | Path, sim, series: SeriesRecorder | None, meshes: MeshRecorder | None = None):
        self.path = Path(path)
        self.sim = sim
        self.series = series
        self.meshes = meshes
        self.attrs: dict = {}
        self.last_status = ""
        """The status of the last complete write ('' before the first)."""
        self._last_flush = time.monotonic()
        lock_output(self.path)            # one writer per file (a second run on the same -o is refused)

    def seconds_since_flush(self) -> float:
        return time.monotonic() - self._last_flush

    def close(self):
        """The run is over: let another process write this file."""
        release_output(self.path)

    def flush(self, status: str, fields: bool | None = None, checkpoint: dict | None = None):
        """Rewrite the whole file; with ``checkpoint`` (a tree, core.runner) also /checkpoint. ``fields``: write
        /fluid (None: the scene's ``output.fields``). A failure while writing removes the partial OUT.h5.tmp
        and leaves the file as it was."""
        sim = self.sim
        if fields is None:
            fields = bool(getattr(getattr(sim.scene, "output", None), "fields", True))
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            grid = self._write(tmp, status, fields, checkpoint)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        os.replace(tmp, self.path)
        self.last_status = status
        if self.meshes:
            write_mesh_xdmf(self.path, self.meshes)
        if grid is not None:
            write_xdmf(self.path, *grid, sim.time)
        elif not fields:
            _drop_stale_sidecar(self.path)
        self._last_flush = time.monotonic()

    def _write(self, tmp: Path, status: str, fields: bool, checkpoint: dict | None):
        """The file's whole content into ``tmp``; returns the fields' grid (shape, spacing, origin) or None."""
        sim = self.sim
        derived = sim.derived()
        with h5py.File(tmp, "w") as h5:
            for k, v in derived.items():
                h5.attrs[k] = _attr_value(v)
            for k, v in self.attrs.items():
                h5.attrs[k] = _attr_value(v)
            h5.attrs["steps"] = sim.step
            h5.attrs["simulated_time"] = sim.time
            h5.attrs["wall_time"] = sim.wall_time
            h5.attrs["status"] = status
            h5.attrs["squeezelab_layout"] = 1
            h5.create_dataset("scene", data=sim.scene.source, dtype=h5py.string_dtype())
            grid = None
            if fields:
                fl = sim.fields()
                if fl:
                    g = h5.create_group("fluid")
                    for name, field in fl.items():
                        value = field.value()
                        d = g.create_dataset(name, data=value, compression="gzip", compression_opts=1)
                        d.attrs["unit"] = field.unit
                        d.attrs["doc"] = field.doc
                        if grid is None and field.origin is not None:
                            grid = (np.shape(value)[:3], field.spacing, field.origin)
                    if grid is not None:
                        g.attrs["origin"] = np.asarray(grid[2])
                        g.attrs["spacing"] = grid[1]
                        g.attrs["unit"] = "m"
            if self.series is not None:
                g = h5.create_group("series")
                t = g.create_dataset("time", data=np.asarray(self.series.time))
                t.attrs["unit"] = "s"
                for name, vals in self.series.values.items():
                    d = g.create_dataset(name, data=np.asarray(vals))
                    d.attrs["unit"] = self.series.units_of(name)
                    d.attrs["doc"] = self.series.observables[name].doc
            if self.meshes:
                self.meshes.write(h5)
            for comp in sim.all_components():
                for name, (values, unit, doc) in getattr(comp, "datasets", lambda: {})().items():
                    d = h5.create_dataset(name, data=np.asarray(values))
                    d.attrs["unit"] = unit
                    d.attrs["doc"] = doc
            if checkpoint is not None:
                from core.checkpoint import write_tree
                try:
                    write_tree(h5.create_group("checkpoint"), checkpoint)
                except TypeError as e:
                    raise _unstorable_state(sim, str(e)) from None
        return grid
