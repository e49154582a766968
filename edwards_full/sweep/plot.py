"""The sweep's own figures (``edwards-full sweep --figures``)."""
from __future__ import annotations

import os
from itertools import product
from pathlib import Path

import numpy as np
import xarray as xr

from .spec import _is_number

STATUS_CODES = {"converged": 0, "stress-target-missed": 1, "not-converged": 2, "interrupted": 3, "failed": 4,
                "pending": 5}


def plot_sweep(ds: xr.Dataset, outdir: str | os.PathLike) -> list[Path]:
    """``status_map.png``: the status of every point over the first two axes (one panel per value of the
    others), each cell labelled with its iterations; ``pf0_map.png``: P_f at the first bin.

    A one-axis sweep or a list is drawn over the point index.
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap

    from ..plots import new_figure, save_figure

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    st = ds["status"]
    dims = list(st.dims)
    if len(dims) == 1:
        st = st.expand_dims("_", axis=1)
        dims = list(st.dims)
    rest = dims[2:]
    panels = list(product(*(range(ds.sizes[d]) for d in rest))) or [()]
    cmap = ListedColormap(["#4daf4a", "#ff7f00", "#e41a1c", "#999999", "#000000", "#dddddd"])
    norm = BoundaryNorm(np.arange(-0.5, 6.5), cmap.N)
    written = []
    for what in ("status", "pf0"):
        fig = new_figure((4.2 * len(panels), 3.8))
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        for ax, sel in zip(axes, panels):
            isel = dict(zip(rest, sel))
            s = st.isel(isel)
            x = ds[dims[1]].values if dims[1] in ds.coords else np.arange(s.shape[1])
            y = ds[dims[0]].values if dims[0] in ds.coords else np.arange(s.shape[0])
            if what == "status":
                codes = np.vectorize(lambda v: STATUS_CODES.get(v, 4))(s.values).astype(float)
                ax.imshow(codes, cmap=cmap, norm=norm, origin="lower", aspect="auto")
                it = ds["iterations"].isel(isel).values.reshape(codes.shape)
                for (i, j), n in np.ndenumerate(it):
                    ax.text(j, i, str(int(n)), ha="center", va="center", fontsize=7, color="white")
            else:
                pf = ds["P_f"].isel(isel).isel(f=0).values.reshape(s.shape)
                im = ax.imshow(pf, origin="lower", aspect="auto", cmap="viridis")
                fig.colorbar(im, ax=ax, label="P_f(f = 0.02)")
            ax.set_xticks(range(len(x)), [f"{v:g}" if _is_number(v) else str(v) for v in x], fontsize=7)
            ax.set_yticks(range(len(y)), [f"{v:g}" if _is_number(v) else str(v) for v in y], fontsize=7)
            ax.set_xlabel(dims[1])
            ax.set_ylabel(dims[0])
            ax.set_title(", ".join(f"{d} = {ds[d].values[i]}" for d, i in isel.items()) or "", fontsize=8)
        if what == "status":
            fig.suptitle("status: green converged, orange stress target missed,\nred not converged, grey "
                         "interrupted, black failed, light pending; the iterations", fontsize=8)
        path = outdir / f"{what}_map.png"
        save_figure(fig, path)
        written.append(path)
    return written

