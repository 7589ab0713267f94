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

Writes are atomic: the whole file is written to ``OUT.h5.tmp`` and renamed over ``OUT.h5``, so an
interrupted run always leaves the last complete file (its ``status`` attribute says ``running``,
``interrupted``, ``failed`` or ``finished``).
"""
from __future__ import annotations

import os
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

    def sample(self, sim=None):
        units = self.sim.units
        self.time.append(self.sim.time)
        for name, obs in self.observables.items():
            self.values[name].append(float(units.from_lattice(obs.value(), obs.quantity)))

    def units_of(self, name: str) -> str:
        return SI_UNIT[self.observables[name].quantity]


def _attr_value(v):
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    if isinstance(v, (int, float, str, np.integer, np.floating, np.ndarray)):
        return v
    return str(v)


def write_xdmf(h5_path: Path, shape, spacing: float, origin, time_value: float):
    """XDMF sidecar so ParaView opens /fluid directly.

    XDMF lists structured dimensions slowest-first; our arrays are [nx, ny, nz] (x slowest), so the
    topology is declared as (nx, ny, nz) with origin and spacing in the same order. ParaView therefore
    shows the x axis of the channel as its third axis: lengths, values and vector components are right,
    only the axis labels are swapped (x <-> z).
    """
    nx, ny, nz = (int(s) for s in shape)
    name = h5_path.name
    dims = f"{nx} {ny} {nz}"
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
    <DataItem Dimensions="{dims} 3" NumberType="Float" Precision="8" Format="HDF">{name}:/fluid/velocity</DataItem>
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
    xmf = h5_path.with_suffix(".xmf")
    tmp = xmf.with_name(xmf.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, xmf)


class OutputFile:
    """Everything a run writes, rewritten atomically at each flush."""

    def __init__(self, path: str | Path, sim, series: SeriesRecorder | None):
        self.path = Path(path)
        self.sim = sim
        self.series = series
        self.attrs: dict = {}
        self._last_flush = time.monotonic()
        if self.path.parent and not self.path.parent.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)

    def maybe_flush(self, interval_s: float, status: str = "running"):
        if time.monotonic() - self._last_flush >= interval_s:
            self.flush(status=status, fields=False)

    def flush(self, status: str, fields: bool = True):
        sim = self.sim
        tmp = self.path.with_name(self.path.name + ".tmp")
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
            if fields:
                fl = sim.fields()
                if fl:
                    g = h5.create_group("fluid")
                    for name, field in fl.items():
                        d = g.create_dataset(name, data=field.value(), compression="gzip", compression_opts=1)
                        d.attrs["unit"] = field.unit
                        d.attrs["doc"] = field.doc
                    geo = getattr(sim.components.get("flow_solver"), "geometry", None)
                    if geo is not None:
                        g.attrs["origin"] = np.asarray(geo.origin)
                        g.attrs["spacing"] = geo.spacing
                        g.attrs["unit"] = "m"
            if self.series is not None:
                g = h5.create_group("series")
                t = g.create_dataset("time", data=np.asarray(self.series.time))
                t.attrs["unit"] = "s"
                for name, vals in self.series.values.items():
                    d = g.create_dataset(name, data=np.asarray(vals))
                    d.attrs["unit"] = self.series.units_of(name)
                    d.attrs["doc"] = self.series.observables[name].doc
        os.replace(tmp, self.path)
        if fields:
            geo = getattr(sim.components.get("flow_solver"), "geometry", None)
            if geo is not None:
                write_xdmf(self.path, geo.shape, geo.spacing, geo.origin, sim.time)
        self._last_flush = time.monotonic()
