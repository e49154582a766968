"""One point of a sweep: its solve (never raising), its file."""
from __future__ import annotations

import contextlib
import resource
import time
import traceback
import warnings
from pathlib import Path

import xarray as xr

from ..config import SolverConfig
from ..scene import Scene

@contextlib.contextmanager
def _threads(kernel_threads: int | None):
    """BLAS on one thread, always: the law's density estimate (matrix products) differs in the last bits
    with the BLAS thread count (measured: log P_Ftheta by 1e-14 between 2 threads and 1, enough to change
    a warm successor's bits); the compiled kernels on ``kernel_threads`` (None: as they are; their sums
    run over fixed blocks, so the count changes no bit)."""
    from threadpoolctl import threadpool_limits

    from .. import kernels

    with threadpool_limits(limits=1, user_api="blas"), \
            (kernels.thread_count(kernel_threads) if kernel_threads else contextlib.nullcontext()):
        yield


def _start_of(predecessor: xr.Dataset | None) -> tuple[xr.Dataset | None, int, str]:
    """(start dataset, its index or -1, the label recorded): warm only from a converged predecessor."""
    if predecessor is None:
        return None, -1, "cold"
    idx = int(predecessor.attrs.get("sweep_index", -1))
    if int(predecessor.attrs.get("converged", 0)) and "log_P_Ftheta" in predecessor:
        return predecessor, idx, f"warm from point {idx}"
    return None, -1, f"cold (predecessor {idx} {predecessor.attrs.get('status', 'failed')})"


def solve_point(payload: dict, predecessor: xr.Dataset | None = None, one_thread: bool = True) -> xr.Dataset:
    """Solve one point; never raises: a point that fails is a dataset with its status and message.

    Parameters
    ----------
    payload : dict
        ``index``, ``scene`` and ``config`` (JSON), ``seed``, ``values`` (JSON), ``outputs`` (names of
        :data:`~edwards_full.sweep.outputs.OUTPUTS`): from :func:`run_sweep`; a point the specification
        keeps refused has ``refused`` (error class, message) and no ``config``: its stub is returned.
    predecessor : xarray.Dataset, optional
        The warm-start predecessor's point dataset (warm sweeps); its law is the start if it converged.
    one_thread : bool
        The compiled kernels on one thread (Dask workers); else on every core (in process), which changes
        no bit (their sums run over fixed blocks).  BLAS runs on one thread either way (:func:`_threads`).

    Returns
    -------
    xarray.Dataset
        The solution dataset (names of :data:`edwards_full.schema.SOLUTION`) with the ``sweep_*``
        attributes, or a stub holding only the attributes.
    """
    from ..api import solve
    from ..errors import SolverFailure
    from .outputs import compute_outputs

    t0, c0 = time.perf_counter(), time.process_time()
    requested = list(payload.get("outputs", ()))
    if payload.get("refused"):
        cls, message = payload["refused"]
        ds = xr.Dataset(attrs={"converged": 0, "status": "failed", "message": message, "scene": payload["scene"],
                               "seed": int(payload["seed"])})
        ds.attrs.update(_sweep_attrs(payload, "cold", -1, [], t0, c0, error=cls))
        return ds
    scene = Scene.from_json(payload["scene"])
    config = SolverConfig.from_json(payload["config"])
    start, start_index, start_label = _start_of(predecessor)
    ds = None
    status, message, error = "failed", "", ""
    outputs: dict = {}
    caught: list = []
    with _threads(1 if one_thread else None), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            sol = solve(scene, config, payload["seed"], start=start)
            if sol.result.status == "interrupted":  # Ctrl-C inside the solve: not a finished point
                raise KeyboardInterrupt
            ds = sol.dataset.copy()
            try:
                outputs = compute_outputs(requested, sol)
            except Exception as err:  # noqa: BLE001 - the solution stands; the outputs say why they are missing
                outputs = {"sweep_output_error": f"{type(err).__name__}: {err}"}
        except SolverFailure as err:
            error = type(err).__name__
            message = str(err)
            partial = getattr(err, "solution", None)
            if partial is not None and partial.result.pooled_parts():
                try:
                    ds = partial.dataset.copy()
                except Exception as err2:  # noqa: BLE001 - the failure is the result; keep its message
                    message += f"; its dataset could not be built ({type(err2).__name__}: {err2})"
        except Exception as err:  # noqa: BLE001 - a point never takes the sweep down with it
            error = type(err).__name__
            message = f"{type(err).__name__}: {err} ({traceback.format_exc(limit=-1).strip().splitlines()[-1]})"
    if ds is None:
        ds = xr.Dataset(attrs={"converged": 0, "status": status, "message": message, "method": config.method,
                               "scene": scene.to_json(), "config": config.to_json(), "seed": int(payload["seed"])})
    elif message:
        ds.attrs.update(converged=0, status="failed", message=message)
    ds.attrs.update(outputs)
    ds.attrs.update(_sweep_attrs(payload, start_label, start_index, caught, t0, c0, error=error))
    return ds


def _sweep_attrs(payload: dict, start_label: str, start_index: int, caught: list, t0: float, c0: float,
                 error: str = "") -> dict:
    names = sorted({type(w.message).__name__ for w in caught})
    return dict(sweep_index=int(payload["index"]), sweep_values=payload["values"], sweep_start=start_label,
                sweep_start_index=start_index, sweep_warnings=", ".join(names), sweep_error=error,
                sweep_warning_messages=" | ".join(dict.fromkeys(str(w.message) for w in caught)),
                sweep_wall_time=time.perf_counter() - t0, sweep_cpu_time=time.process_time() - c0,
                sweep_peak_memory=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)


def _write_point(ds: xr.Dataset, path: Path) -> None:
    from ..io import write

    write(ds, path)  # atomic: a temporary file, then a rename


def _read_point(path: Path) -> xr.Dataset:
    with xr.open_dataset(path, engine="netcdf4") as ds:
        return ds.load()

