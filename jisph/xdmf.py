"""The XDMF 3 sidecar of a run file, so ParaView opens its snapshots as a time series.

``run.xdmf`` beside ``run.h5`` describes the snapshots as a temporal collection of Polyvertex
grids (open the ``.xdmf``, pick the "Xdmf3 Reader"). The run writer rewrites it after every
snapshot, listing only rows already flushed to the HDF5 file; :func:`write_xdmf` rewrites it
for an existing run file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

from jisph.io import _SNAP_FIELDS, PathLike, _atomic_write_text, load

__all__ = ["write_xdmf", "xdmf_text"]


_XDMF_TYPES = {"f": "Float", "i": "Int", "u": "UInt"}


def _dtype_attrs(dtype) -> str:
    dt = np.dtype(dtype)
    nt = _XDMF_TYPES[dt.kind]
    if dt.kind == "u" and dt.itemsize == 1:
        nt = "UChar"
    return f'NumberType="{nt}" Precision="{dt.itemsize}"'


_SNAP_DTYPES = {"r": "f8", "u": "f8", "p": "f8", "rho": "f8", "surface": "u1"}


def xdmf_text(h5_name: str, times: ArrayLike, *, n: int, shapes: dict | None = None,
              kind_dtype: DTypeLike = "i4") -> str:
    """XDMF 3 text for the snapshots of run file ``h5_name`` (a path relative to the XDMF file).

    times: snapshot times [s] (S,); n: particle count. One Polyvertex grid per snapshot,
    geometry /snapshots/r (XY), attributes p [Pa], rho [kg/m³], u [m/s], surface, kind.
    """
    times = np.asarray(times, dtype=np.float64)
    s_count = len(times)
    shapes = shapes or {}

    def slab(field: str, k: int, comps: int) -> str:
        full = shapes.get(field, (s_count, n, comps) if comps > 1 else (s_count, n))
        full = (s_count, *full[1:])
        dims = " ".join(str(d) for d in full)
        sel_dims = f"{n} {comps}" if comps > 1 else f"{n}"
        if comps > 1:
            start, stride, count = f"{k} 0 0", "1 1 1", f"1 {n} {comps}"
        else:
            start, stride, count = f"{k} 0", "1 1", f"1 {n}"
        rank = len(full)
        return (
            f'<DataItem ItemType="HyperSlab" Dimensions="{sel_dims}" Type="HyperSlab">\n'
            f'          <DataItem Dimensions="3 {rank}" Format="XML">'
            f"{start} {stride} {count}</DataItem>\n"
            f'          <DataItem Dimensions="{dims}" {_dtype_attrs(_SNAP_DTYPES[field])} '
            f'Format="HDF">{h5_name}:/snapshots/{field}</DataItem>\n'
            "        </DataItem>"
        )

    grids = []
    for k, t in enumerate(times):
        attrs = []
        for name, comps, atype in (("p", 1, "Scalar"), ("rho", 1, "Scalar"),
                                   ("u", 2, "Vector"), ("surface", 1, "Scalar")):
            attrs.append(
                f'      <Attribute Name="{name}" AttributeType="{atype}" Center="Node">\n'
                f"        {slab(name, k, comps)}\n      </Attribute>"
            )
        attrs.append(
            '      <Attribute Name="kind" AttributeType="Scalar" Center="Node">\n'
            f'        <DataItem Dimensions="{n}" {_dtype_attrs(kind_dtype)} Format="HDF">'
            f"{h5_name}:/particles/kind</DataItem>\n      </Attribute>"
        )
        grids.append(
            f'    <Grid Name="snapshot_{k:05d}" GridType="Uniform">\n'
            f'      <Time Value="{float(t)!r}"/>\n'
            f'      <Topology TopologyType="Polyvertex" NumberOfElements="{n}" '
            'NodesPerElement="1"/>\n'
            f'      <Geometry GeometryType="XY">\n        {slab("r", k, 2)}\n      </Geometry>\n'
            + "\n".join(attrs) + "\n    </Grid>"
        )
    return (
        '<?xml version="1.0" ?>\n'
        '<Xdmf xmlns:xi="http://www.w3.org/2001/XInclude" Version="3.0">\n'
        "  <Domain>\n"
        '  <Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
        + "\n".join(grids)
        + ("\n" if grids else "")
        + "  </Grid>\n  </Domain>\n</Xdmf>\n"
    )


def write_xdmf(run_path: PathLike, xdmf_path: PathLike | None = None) -> Path:
    """(Re)write the XDMF sidecar of an existing run file; returns its path.

    xdmf_path defaults to the run file with suffix ``.xdmf``. Only committed snapshots are listed.
    """
    run_path = Path(run_path)
    run = load(run_path)
    xdmf_path = Path(xdmf_path) if xdmf_path is not None else run_path.with_suffix(".xdmf")
    snaps = run["snapshots"]
    n = int(run["particles"]["kind"].shape[0])
    shapes = {k: snaps[k].shape for k in _SNAP_FIELDS}
    rel = os.path.relpath(run_path.resolve(), xdmf_path.resolve().parent)
    text = xdmf_text(rel, snaps["time"], n=n, shapes=shapes,
                     kind_dtype=run["particles"]["kind"].dtype)
    _atomic_write_text(xdmf_path, text)
    return xdmf_path
