"""Trees of run state in HDF5: what a checkpoint (/checkpoint of an output file) is made of.

A tree is a dict (str or int keys), list or tuple of: dicts, lists, tuples, numpy arrays, numpy scalars,
Python bool/int/float/str and None, i.e. what ``snapshot()`` of a component returns and the runner's
position. ``write_tree`` stores it in an HDF5 group and ``read_tree`` gives back the same types and the
same bits:

* a dict, list or tuple is a group (attribute ``__type__``, ``__keys__`` the key order as JSON);
* a scalar is an attribute of its group (None: named in ``__none__``);
* an array is a dataset (gzip with the byte shuffle from 4 KiB on); identical arrays are written once and
  hard-linked (the good state and the current state often share most of their arrays);
* a list or tuple of plain floats (or of plain ints) is one dataset, e.g. a history.

Only these types are accepted (no pickle: reading a file never runs code from it).
"""
from __future__ import annotations

import hashlib
import json

import h5py
import numpy as np

COMPRESS_FROM = 4096
"""Arrays of at least this many bytes are compressed."""


def _name(key) -> str:
    if isinstance(key, bool) or not isinstance(key, (str, int)):
        raise TypeError(f"checkpoint keys must be str or int, not {key!r}")
    if isinstance(key, int):
        return f"#{key}"
    if not key or "/" in key or key.startswith(("#", "__")) or key == ".":
        raise TypeError(f"checkpoint key {key!r} cannot be stored (empty, '/', or starts with '#' or '__')")
    return key


def _key(name: str):
    return int(name[1:]) if name.startswith("#") else name


def _numeric_list(v) -> str | None:
    """'float' or 'int' when every element of the list/tuple is a plain Python float (or int)."""
    if all(type(x) is float for x in v):
        return "float"
    if v and all(type(x) is int for x in v):
        return "int"
    return None


class _Writer:
    def __init__(self, level: int):
        self.level = level
        self.seen: dict = {}

    def array(self, g, name: str, a: np.ndarray):
        if a.dtype.hasobject:
            raise TypeError(f"object arrays cannot be checkpointed ({g.name}/{name})")
        key = (a.dtype.str, a.shape, hashlib.blake2b(a.tobytes()).digest())
        if key in self.seen:
            g[name] = self.seen[key]          # a hard link to the identical array written before
            return
        opts = {"compression": "gzip", "compression_opts": self.level, "shuffle": True} \
            if a.nbytes >= COMPRESS_FROM and a.ndim else {}
        d = g.create_dataset(name, data=a, **opts)
        d.attrs["__type__"] = "array"
        self.seen[key] = d

    def container(self, g, obj):
        if isinstance(obj, dict):
            g.attrs["__type__"] = "dict"
            items = [(_name(k), v) for k, v in obj.items()]
        elif isinstance(obj, (list, tuple)):
            g.attrs["__type__"] = "tuple" if isinstance(obj, tuple) else "list"
            items = [(str(i), v) for i, v in enumerate(obj)]
        else:
            raise TypeError(f"not a dict, list or tuple: {type(obj).__name__}")
        g.attrs["__keys__"] = json.dumps([n for n, _ in items])
        nones = []
        for name, v in items:
            if v is None:
                nones.append(name)
            elif isinstance(v, np.generic):       # before float: np.float64 is a float
                d = g.create_dataset(name, data=v)
                d.attrs["__type__"] = "scalar"
            elif isinstance(v, (bool, int, float, str)):
                g.attrs[name] = v
            elif isinstance(v, np.ndarray):
                self.array(g, name, v)
            elif isinstance(v, (list, tuple)) and _numeric_list(v):
                kind = _numeric_list(v)
                d = g.create_dataset(name, data=np.asarray(v, dtype=np.float64 if kind == "float" else np.int64))
                d.attrs["__type__"] = ("tuple" if isinstance(v, tuple) else "list")
            elif isinstance(v, (dict, list, tuple)):
                self.container(g.create_group(name), v)
            else:
                raise TypeError(f"cannot checkpoint a {type(v).__name__} ({g.name}/{name})")
        if nones:
            g.attrs["__none__"] = json.dumps(nones)


def write_tree(group: h5py.Group, tree, level: int = 4):
    """Store ``tree`` (a dict, list or tuple) in the empty ``group``."""
    _Writer(level).container(group, tree)


def _plain(v):
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    if isinstance(v, bytes):
        return v.decode()
    return v


def read_tree(group: h5py.Group):
    """The tree stored by ``write_tree`` in ``group``."""
    kind = group.attrs["__type__"]
    names = json.loads(group.attrs["__keys__"])
    nones = set(json.loads(group.attrs.get("__none__", "[]")))
    values = []
    for name in names:
        if name in nones:
            values.append(None)
        elif name in group.attrs:
            values.append(_plain(group.attrs[name]))
        else:
            obj = group[name]
            if isinstance(obj, h5py.Group):
                values.append(read_tree(obj))
                continue
            t = obj.attrs["__type__"]
            data = obj[()]
            if t == "array":
                values.append(np.asarray(data))
            elif t == "scalar":
                values.append(data)
            elif t == "list":
                values.append(data.tolist())
            else:
                values.append(tuple(data.tolist()))
    if kind == "dict":
        return {_key(n): v for n, v in zip(names, values)}
    return tuple(values) if kind == "tuple" else values
