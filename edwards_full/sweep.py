"""Sweeps: many scenes in one job, in process or on a Dask cluster, resumable, optionally warm-started.

A sweep specification (JSON, :func:`load_spec`) names a base scene and settings and the fields to
vary, as a product grid (``axes``) or an explicit list (``points``)::

    {"scene": {"fabric": {"kind": "anisotropic", "quartered": false}},
     "config": {"n_grains": 50000},
     "seed": 0,
     "axes": {"stress.ratio": [1.0, 1.5, 2.0], "fabric.epsilon": [0.0, 0.5], "method": ["full", "msa-1"]}}

A field is a scene field by its dotted path (``fabric.epsilon``, ``fabric.kind``, ``stress.w_x``,
``protocol``; ``stress.ratio`` sets <w_x>/<w_y> at the base scene's <t>), a settings field
(``method``, ``k``, ``n_grains``, ``grid.n_x``, ...), or ``seed``: replica labels (every point has
its own seed anyway; with ``"seeds": "replica"`` the points of one replica share theirs: common
random numbers across the other fields).  Everything is checked before any solve (:class:`~edwards_full.errors.SweepError`,
one line naming the field or the point).

Each point is one :func:`~edwards_full.api.solve`, seeded by :func:`point_seed`, a
``SeedSequence(sweep seed)`` child keyed by the point's index (or its replica, :meth:`SweepSpec.seed_of`): never by the order points finish,
so the executor and the worker count change no bit.  A finished point is written at once,
atomically, as ``<out>.points/<index>.nc`` (a solution file with the ``sweep_*`` attributes of
:data:`edwards_full.schema.SWEEP`; a stub with the status where nothing could be computed);
``resume=True`` redoes only the points without a file, and the combined file is built from the
point files, so a resumed sweep's is the same as an uninterrupted one's.  Failed, unconverged and
stress-target-missing points are kept with their status, never dropped.

Warm starts (``warm=True``): a point starts from the converged law of its predecessor along the
first axis (index i - 1 on that axis, the others equal; for a list, the previous point), a fixed
chain, not whichever neighbour finished first; a point whose predecessor did not converge starts
cold.  The start used is recorded per point (``start``, ``start_index``).

The combined Dataset (:func:`combine`) has the sweep axes as dimensions (a list: one ``point``
dimension).  Everything in it is a function of the specification, except the measured
:data:`TIMING_VARIABLES`.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import resource
import sys
import time
import traceback
import warnings
from dataclasses import dataclass, fields
from itertools import product
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import xarray as xr

from .config import GridSpec, SolverConfig
from .errors import ConfigError, SceneError, SweepError
from .scene import Fabric, Scene, Stress

__all__ = ["SweepSpec", "Point", "load_spec", "parse_spec", "point_seed", "run_sweep", "solve_point",
           "combine", "collect", "prepare", "points_dir", "TIMING_VARIABLES", "SPEC_KEYS", "plot_sweep", "check_scheduler"]

#: the keys of a sweep specification
SPEC_KEYS = ("description", "scene", "config", "seed", "seeds", "axes", "points")

#: measured, not computed: the only variables of a combined file that differ between runs
TIMING_VARIABLES = ("wall_time", "cpu_time", "peak_memory")

_SCENE_FIELDS = (tuple(f"fabric.{f.name}" for f in fields(Fabric)) + tuple(f"stress.{f.name}" for f in fields(Stress))
                 + ("stress.ratio", "protocol"))
_CONFIG_FIELDS = tuple(f.name for f in fields(SolverConfig) if f.name != "grid") \
    + tuple(f"grid.{f.name}" for f in fields(GridSpec))
#: every field a sweep may vary
FIELDS = _SCENE_FIELDS + _CONFIG_FIELDS + ("seed",)


def point_seed(sweep_seed: int, index: int) -> int:
    """The seed of point ``index``: ``SeedSequence(sweep_seed).spawn(n)[index]``, as a 63-bit integer.

    ``SeedSequence(s, spawn_key=(i,))`` is the i-th spawned child of ``SeedSequence(s)`` whatever
    ``n``; the integer is what :func:`~edwards_full.api.solve` takes (and a solution file records).
    """
    state = np.random.SeedSequence(int(sweep_seed), spawn_key=(int(index),)).generate_state(1, np.uint64)
    return int(state[0] >> np.uint64(1))


def _dim_name(path: str) -> str:
    return path.replace(".", "_")


@dataclass(frozen=True)
class Point:
    """One point of a sweep: its flat index, its position on the axes and the values of the fields."""

    index: int
    position: tuple[int, ...]
    values: dict[str, Any]


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep.

    Attributes
    ----------
    scene : dict
        The base scene (``Scene.to_dict``).
    config : dict
        The base settings (keyword arguments of :class:`~edwards_full.config.SolverConfig`).
    seed : int
        The sweep's root seed.
    fields : tuple of str
        The fields varied, in order (for a grid: the axes; the first is the warm-start chain's).
    values : tuple of tuple
        A grid: the values of each axis; a list: one tuple per point (in ``fields`` order).
    grid : bool
        Product grid (True) or explicit list.
    description : str
    """

    scene: dict
    config: dict
    seed: int
    fields: tuple[str, ...]
    values: tuple[tuple, ...]
    grid: bool = True
    description: str = ""
    seeds: str = "index"

    def seed_of(self, point: Point) -> int:
        """The point's seed: :func:`point_seed` of its index, or with ``seeds = "replica"`` of its position on
        the ``seed`` axis (common random numbers: every point of one replica draws the same grains and
        candidates whatever the other fields, as a study of one field's effect wants)."""
        if self.seeds == "replica":
            if self.grid:
                return point_seed(self.seed, point.position[self.fields.index("seed")])
            return point_seed(self.seed, int(point.values["seed"]))
        return point_seed(self.seed, point.index)

    # -- the points ---------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.values) if self.grid else (len(self.values),)

    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(_dim_name(f) for f in self.fields) if self.grid else ("point",)

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    def points(self) -> list[Point]:
        if self.grid:
            return [Point(i, pos, {f: self.values[a][p] for a, (f, p) in enumerate(zip(self.fields, pos))})
                    for i, pos in enumerate(product(*(range(len(v)) for v in self.values)))]
        return [Point(i, (i,), dict(zip(self.fields, row))) for i, row in enumerate(self.values)]

    def predecessor(self, point: Point) -> int | None:
        """The warm-start predecessor of ``point``: one step back along the first axis (a list: the previous
        point), or None at the chain's start."""
        if point.position[0] == 0:
            return None
        if not self.grid:
            return point.index - 1
        return point.index - int(np.prod(self.shape[1:]))

    # -- one point's scene and settings -------------------------------------------------------------
    def scene_config(self, point: Point) -> tuple[Scene, SolverConfig]:
        """The point's scene and settings; SceneError / ConfigError as they refuse a value."""
        scene = json.loads(json.dumps(self.scene))
        config = json.loads(json.dumps(self.config))
        for path, value in point.values.items():
            if path == "seed":
                continue
            if path == "stress.ratio":
                st = scene.setdefault("stress", {})
                t = float(st.get("w_x", 0.5)) + float(st.get("w_y", 0.5))
                if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
                    raise SceneError(f"stress ratio must be a positive number, got {value!r}")
                st["w_x"], st["w_y"] = t * value / (1 + value), t / (1 + value)
            elif path in _SCENE_FIELDS:
                if "." in path:
                    group, name = path.split(".")
                    scene.setdefault(group, {})[name] = value
                else:
                    scene[path] = value
            elif path.startswith("grid."):
                config.setdefault("grid", {})[path[5:]] = value
            else:
                config[path] = value
        sc = Scene.from_dict(scene)
        cfg = dict(config)
        grid = cfg.pop("grid", None)
        try:
            c = SolverConfig(**cfg, **({"grid": GridSpec(**grid)} if grid is not None else {}))
        except TypeError as err:
            raise ConfigError(f"bad config field: {err}") from None
        except ValueError as err:  # GridSpec's checks
            if isinstance(err, ConfigError):
                raise
            raise ConfigError(str(err)) from None
        return sc, c

    def point_label(self, point: Point) -> str:
        return ", ".join(f"{k} = {v!r}" for k, v in point.values.items())

    def to_json(self) -> str:
        """Canonical JSON (what a points directory records: a resume must be of the same sweep)."""
        body = {"scene": self.scene, "config": self.config, "seed": self.seed, "description": self.description}
        if self.seeds != "index":
            body["seeds"] = self.seeds
        if self.grid:
            body["axes"] = [[f, list(v)] for f, v in zip(self.fields, self.values)]
        else:
            body["points"] = [dict(zip(self.fields, row)) for row in self.values]
        return json.dumps(body, sort_keys=True)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def parse_spec(data: Any, where: str = "sweep") -> SweepSpec:
    """Validate a specification (a dict, as read from JSON) completely: every point's scene, settings and
    method rules are checked here, before any solve.

    Raises
    ------
    SweepError
        One line naming the problem: an unknown key or field, an empty or mixed-type axis, a value the
        scene or the settings refuse (with the point), a rule of the method.
    """
    from .solver import check_method

    if not isinstance(data, dict):
        raise SweepError(f"{where}: a sweep must be a JSON object with axes or points")
    unknown = sorted(set(data) - set(SPEC_KEYS))
    if unknown:
        raise SweepError(f"{where}: unknown key(s) {unknown}; a sweep has {', '.join(SPEC_KEYS)}")
    if ("axes" in data) == ("points" in data):
        raise SweepError(f"{where}: give axes (a product grid) or points (an explicit list), exactly one")
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise SweepError(f"{where}: seed must be an integer >= 0, got {seed!r}")
    scene = data.get("scene", {})
    config = data.get("config", {})
    if not isinstance(scene, dict) or not isinstance(config, dict):
        raise SweepError(f"{where}: scene and config must be JSON objects")
    if "seed" in config:
        raise SweepError(f"{where}: the seed is the sweep's (top-level seed), not a config field")
    try:
        base = Scene.from_dict(scene)
    except SceneError as err:
        raise SweepError(f"{where}: bad base scene: {err}") from None
    scene = base.to_dict()

    def check_field(f):
        if not isinstance(f, str) or f not in FIELDS:
            raise SweepError(f"{where}: unknown sweep field {f!r}; choose a scene field ({', '.join(_SCENE_FIELDS)}), "
                             f"a config field (method, k, n_grains, ... grid.n_x, ...) or seed")
        return f

    if "axes" in data:
        axes = data["axes"]
        if isinstance(axes, dict):
            items = list(axes.items())
        elif isinstance(axes, list) and all(isinstance(a, dict) and set(a) == {"field", "values"} for a in axes):
            items = [(a["field"], a["values"]) for a in axes]
        else:
            raise SweepError(f"{where}: axes must be an object {{field: [values]}} or a list of {{field, values}}")
        if not items:
            raise SweepError(f"{where}: no axes")
        names = [check_field(f) for f, _ in items]
        values = []
        for f, v in items:
            if not isinstance(v, list) or not v:
                raise SweepError(f"{where}: axis {f!r} is empty (give a non-empty list of values)")
            if not (all(_is_number(x) for x in v) or all(isinstance(x, str) for x in v)
                    or all(isinstance(x, bool) for x in v)):
                raise SweepError(f"{where}: axis {f!r} mixes types ({v!r}); give numbers, strings or booleans")
            if len(set(map(json.dumps, v))) != len(v):
                raise SweepError(f"{where}: axis {f!r} repeats a value ({v!r}); replicas are a seed axis")
            values.append(tuple(v))
        grid = True
    else:
        pts = data["points"]
        if not isinstance(pts, list) or not pts:
            raise SweepError(f"{where}: points must be a non-empty list of objects {{field: value}}")
        if not all(isinstance(p, dict) and p for p in pts):
            raise SweepError(f"{where}: every point must be a non-empty object {{field: value}}")
        names = [check_field(f) for f in pts[0]]
        for i, p in enumerate(pts):
            if set(p) != set(names):
                raise SweepError(f"{where}: point {i} sets {sorted(p)}, point 0 {sorted(names)}; every point "
                                 "must set the same fields")
        values = [tuple(p[f] for f in names) for p in pts]
        for a, f in enumerate(names):
            col = [row[a] for row in values]
            if not (all(_is_number(x) for x in col) or all(isinstance(x, str) for x in col)
                    or all(isinstance(x, bool) for x in col)):
                raise SweepError(f"{where}: field {f!r} mixes types across points ({col!r})")
        grid = False
    if len(set(names)) != len(names):
        raise SweepError(f"{where}: a field is given twice ({names})")
    if "stress.ratio" in names and ({"stress.w_x", "stress.w_y"} & set(names)):
        raise SweepError(f"{where}: stress.ratio and stress.w_x / stress.w_y set the same loads; vary one")
    seeds = data.get("seeds", "index")
    if seeds not in ("index", "replica"):
        raise SweepError(f"{where}: seeds must be 'index' (each point its own) or 'replica' (one per value of the "
                         f"seed axis), got {seeds!r}")
    if seeds == "replica":
        if "seed" not in names:
            raise SweepError(f"{where}: seeds = 'replica' needs a seed axis (the replicas)")
        if not grid and not all(isinstance(row[names.index("seed")], int) and row[names.index("seed")] >= 0
                                for row in values):
            raise SweepError(f"{where}: seeds = 'replica' in a list needs integer seed labels >= 0")
    spec = SweepSpec(scene, config, seed, tuple(names), tuple(values), grid, str(data.get("description", "")),
                     seeds)
    for pt in spec.points():  # every value and every rule of the method, before any work
        try:
            sc, cfg = spec.scene_config(pt)
            check_method(sc, cfg)
        except (SceneError, ConfigError) as err:
            raise SweepError(f"{where}: point {pt.index} ({spec.point_label(pt)}): {err}") from None
    return spec


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read and validate a sweep specification file (:func:`parse_spec`)."""
    p = Path(path)
    if not p.exists():
        raise SweepError(f"sweep file {p} does not exist")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as err:
        raise SweepError(f"sweep file {p} is not valid JSON: {err}") from None
    return parse_spec(data, str(p))


def points_dir(out: str | os.PathLike) -> Path:
    """Where the point files of the combined output ``out`` live: ``SWEEP.nc`` -> ``SWEEP.points/``."""
    out = Path(out)
    return out.with_name((out.stem if out.suffix == ".nc" else out.name) + ".points")


# -- one point ----------------------------------------------------------------------------------------
@contextlib.contextmanager
def _threads(kernel_threads: int | None):
    """BLAS on one thread, always: the law's density estimate (matrix products) differs in the last bits
    with the BLAS thread count (measured: log P_Ftheta by 1e-14 between 2 threads and 1, enough to change
    a warm successor's bits); the compiled kernels on ``kernel_threads`` (None: as they are; their sums
    run over fixed blocks, so the count changes no bit)."""
    from threadpoolctl import threadpool_limits

    from . import kernels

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
        ``index``, ``scene`` and ``config`` (JSON), ``seed``, ``values`` (JSON): from :func:`run_sweep`.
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
    from .api import solve
    from .errors import SolverFailure

    t0, c0 = time.perf_counter(), time.process_time()
    scene = Scene.from_json(payload["scene"])
    config = SolverConfig.from_json(payload["config"])
    start, start_index, start_label = _start_of(predecessor)
    ds = None
    status, message = "failed", ""
    caught: list = []
    with _threads(1 if one_thread else None), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            sol = solve(scene, config, payload["seed"], start=start)
            if sol.result.status == "interrupted":  # Ctrl-C inside the solve: not a finished point
                raise KeyboardInterrupt
            ds = sol.dataset.copy()
        except SolverFailure as err:
            message = str(err)
            partial = getattr(err, "solution", None)
            if partial is not None and partial.result.pooled is not None:
                try:
                    ds = partial.dataset.copy()
                except Exception as err2:  # noqa: BLE001 - the failure is the result; keep its message
                    message += f"; its dataset could not be built ({type(err2).__name__}: {err2})"
        except Exception as err:  # noqa: BLE001 - a point never takes the sweep down with it
            message = f"{type(err).__name__}: {err} ({traceback.format_exc(limit=-1).strip().splitlines()[-1]})"
    if ds is None:
        ds = xr.Dataset(attrs={"converged": 0, "status": status, "message": message, "method": config.method,
                               "scene": scene.to_json(), "config": config.to_json(), "seed": int(payload["seed"])})
    elif message:
        ds.attrs.update(converged=0, status="failed", message=message)
    names = sorted({type(w.message).__name__ for w in caught})
    ds.attrs.update(sweep_index=int(payload["index"]), sweep_values=payload["values"], sweep_start=start_label,
                    sweep_start_index=start_index, sweep_warnings=", ".join(names),
                    sweep_warning_messages=" | ".join(dict.fromkeys(str(w.message) for w in caught)),
                    sweep_wall_time=time.perf_counter() - t0, sweep_cpu_time=time.process_time() - c0,
                    sweep_peak_memory=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    return ds


def _write_point(ds: xr.Dataset, path: Path) -> None:
    from .io import write

    write(ds, path)  # atomic: a temporary file, then a rename


def _read_point(path: Path) -> xr.Dataset:
    with xr.open_dataset(path, engine="netcdf4") as ds:
        return ds.load()


# -- combining the points -------------------------------------------------------------------------------
def _scalar_names() -> tuple[str, ...]:
    """The solution's scalar variables (fits with errors, mean_F_t1, ratio_wx_Fx): one value per point."""
    from .schema import SOLUTION

    return tuple(n.name for g in SOLUTION for n in g.names if n.dims == () and not n.coord)


#: (name, dtype, fill): a point's global attributes carried over as variables
_ATTR_VARS = (("converged", np.int8, 0), ("status", object, ""), ("message", object, ""),
              ("converged_at", np.int64, -1), ("contraction", float, np.nan), ("mean_F", float, np.nan),
              ("lambda_x", float, np.nan), ("lambda_y", float, np.nan), ("n_eff_contacts", float, np.nan),
              ("symmetry_model", object, ""))


def _point_values(ds: xr.Dataset) -> dict[str, Any]:
    """What the combined file keeps of one point file."""
    a = ds.attrs
    out: dict[str, Any] = {}
    nan200 = np.full(200, np.nan)
    out["P_f"] = ds["P_f"].values if "P_f" in ds else nan200
    out["P_fx"] = ds["P_fx"].values if "P_fx" in ds else nan200
    for n in _scalar_names():
        out[n] = float(ds[n].values) if n in ds else np.nan
    for n, dtype, fill in _ATTR_VARS:
        v = a.get(n, fill)
        out[n] = str(v) if dtype is object else v
    if "iteration" in ds.coords:
        h = {k: ds[k].values for k in ("residual", "residual_lag", "noise_floor", "ess", "mean_w_x", "mean_w_y")
             if k in ds}
        out["iterations"] = int(ds.sizes["iteration"])
        out["residual_final"] = float(h["residual"][-1])
        out["residual_lag_final"] = float(h["residual_lag"][-1])
        out["noise_floor_final"] = float(h["noise_floor"][-1])
        out["ess_final"] = float(h["ess"][-1])
        out["load_ratio"] = float(h["mean_w_x"][-1] / h["mean_w_y"][-1])
    else:
        out.update(iterations=0, residual_final=np.nan, residual_lag_final=np.nan, noise_floor_final=np.nan,
                   ess_final=np.nan, load_ratio=np.nan)
    stress = json.loads(a["scene"])["stress"]
    out["target_ratio"] = float(stress["w_x"]) / float(stress["w_y"])
    out["point_seed"] = int(a["seed"])
    out["point_index"] = int(a["sweep_index"])
    out["start"] = str(a["sweep_start"])
    out["start_index"] = int(a["sweep_start_index"])
    out["warnings"] = str(a["sweep_warnings"])
    out["wall_time"] = float(a["sweep_wall_time"])
    out["cpu_time"] = float(a.get("sweep_cpu_time", np.nan))
    out["peak_memory"] = float(a["sweep_peak_memory"])
    return out


def combine(spec: SweepSpec, datasets: list[xr.Dataset], warm: bool = False) -> xr.Dataset:
    """Stack the point datasets (by index) into one Dataset whose dimensions are the sweep axes.

    Every variable is named as in :data:`edwards_full.schema.SWEEP` (``P_f`` over the axes and ``f``,
    each fit and its error, ``converged``, ``status``, ``iterations``, ...).
    """
    from . import __version__
    from .schema import GRIDS, sweep_variable

    rows = [_point_values(ds) for ds in datasets]
    shape, dims = spec.shape, spec.dims
    variables: dict[str, xr.Variable] = {}
    for name in rows[0]:
        col = [r[name] for r in rows]
        if isinstance(col[0], np.ndarray):
            data = np.stack(col).reshape(shape + col[0].shape)
        elif isinstance(col[0], str):
            data = np.array(col, dtype=object).reshape(shape)
        else:
            data = np.asarray(col).reshape(shape)
        variables[name] = sweep_variable(name, dims, data)
    centres = {k: 0.5 * (GRIDS[e][1:] + GRIDS[e][:-1]) for k, e in (("f", "f_edges"), ("fx", "fx_edges"))}
    coords: dict[str, Any] = {k: sweep_variable(k, (), v) for k, v in centres.items()}
    if spec.grid:
        for f, d, v in zip(spec.fields, dims, spec.values):
            coords[d] = xr.Variable((d,), np.asarray(v), attrs={"long_name": f"sweep axis {f}", "units": "1",
                                                                 "field": f})
    else:
        coords["point"] = xr.Variable(("point",), np.arange(spec.n_points),
                                      attrs={"long_name": "point of the sweep's list", "units": "1"})
        for a, f in enumerate(spec.fields):
            coords[_dim_name(f)] = xr.Variable(("point",), np.asarray([row[a] for row in spec.values]),
                                               attrs={"long_name": f"sweep field {f}", "units": "1", "field": f})
    status = variables["status"].values.ravel()
    attrs = {
        "Conventions": "CF-1.8", "title": "edwards_full sweep", "source": f"edwards_full {__version__}",
        "history": "edwards-full sweep", "description": spec.description, "spec": spec.to_json(),
        "sweep_seed": int(spec.seed), "fields": json.dumps(list(spec.fields)), "grid": int(spec.grid),
        "warm": int(bool(warm)), "n_points": int(spec.n_points),
        "n_converged": int(np.sum(status == "converged")), "n_failed": int(np.sum(status == "failed")),
        "timing_variables": " ".join(TIMING_VARIABLES),
    }
    return xr.Dataset(variables, coords=coords, attrs=attrs)


# -- running a sweep ------------------------------------------------------------------------------------
class _Progress:
    """``[sweep] done / total, running, failed, time left`` on stderr (a line every few seconds)."""

    def __init__(self, total: int, already: int, stream=None, every: float = 5.0) -> None:
        self.total, self.done, self.failed, self.running = total, already, 0, 0
        self.already, self.t0, self.last = already, time.perf_counter(), -1e9
        self.stream, self.every = stream or sys.stderr, every
        self.shown = -1  # the done count of the last line written

    def update(self, done: int | None = None, running: int | None = None, failed: int | None = None,
               force: bool = False) -> None:
        self.done = self.done if done is None else done
        self.running = self.running if running is None else running
        self.failed = self.failed if failed is None else failed
        now = time.perf_counter()
        if not force and now - self.last < self.every and self.done < self.total:
            return
        self.last, self.shown = now, self.done
        new = self.done - self.already
        el = now - self.t0
        left = (self.total - self.done) * el / new if new > 0 else math.nan
        eta = f"{left:6.0f} s" if math.isfinite(left) else "     - "
        self.stream.write(f"[sweep] {self.done}/{self.total} points done, {self.running} running, "
                          f"{self.failed} failed  time left {eta}  ({el:.0f} s)\n")
        self.stream.flush()


def check_scheduler(address: str, timeout: float = 10.0):
    """A client of the scheduler at ``address``, or SweepError naming why not (before any solve)."""
    from .sampling import need_dask

    distributed = need_dask()
    if not isinstance(address, str) or ":" not in address:
        raise SweepError(f"--scheduler {address!r} is not an address (give e.g. tcp://host:8786)")
    try:
        return distributed.Client(address, timeout=f"{timeout}s")
    except (OSError, TimeoutError, ValueError) as err:
        raise SweepError(f"cannot connect to the Dask scheduler at {address}: {err}") from None


def _local_cluster(workers: int):
    import logging

    from .sampling import need_dask

    distributed = need_dask()
    one = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}
    # processes of one thread each (the points are GIL-bound Python between the kernels); the
    # environment is set before each worker starts (numba reads NUMBA_NUM_THREADS at import)
    cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.CRITICAL, env=one)
    return cluster, distributed.Client(cluster)


def prepare(spec: SweepSpec, out: str | os.PathLike, warm: bool = False, resume: bool = True) -> Path:
    """The points directory of ``out`` for ``spec``, created with its record (``sweep.json``) if new.

    Raises
    ------
    SweepError
        It holds another sweep's points (another specification or warm flag), or, without ``resume``,
        finished points of this one.
    """
    pdir = points_dir(out)
    record = json.dumps({"spec": json.loads(spec.to_json()), "warm": bool(warm)}, sort_keys=True)
    marker = pdir / "sweep.json"
    if pdir.exists():
        if not marker.exists() or marker.read_text() != record:
            raise SweepError(f"{pdir} holds the points of another sweep (a different specification or --warm); "
                             "remove it or choose another --out")
        if not resume and any(pdir.glob("[0-9]*.nc")):
            raise SweepError(f"{pdir} already holds finished points of this sweep; pass --resume to continue, "
                             "or remove it")
    else:
        pdir.mkdir(parents=True)
        marker.write_text(record)
    return pdir


def collect(spec: SweepSpec, out: str | os.PathLike, warm: bool = False) -> xr.Dataset:
    """The combined dataset of the points finished so far (a running or interrupted sweep); the others
    have status ``pending`` and NaN values.  Writes nothing."""
    pdir = points_dir(out)
    dss = []
    for p in spec.points():
        f = pdir / f"{p.index}.nc"
        if f.exists():
            dss.append(_read_point(f))
        else:
            sc, cfg = spec.scene_config(p)
            dss.append(xr.Dataset(attrs={"converged": 0, "status": "pending", "message": "not solved yet",
                                         "scene": sc.to_json(), "seed": spec.seed_of(p),
                                         "sweep_index": p.index, "sweep_start": "", "sweep_start_index": -1,
                                         "sweep_warnings": "", "sweep_wall_time": np.nan, "sweep_cpu_time": np.nan,
                                         "sweep_peak_memory": np.nan}))
    return combine(spec, dss, warm=warm)


def run_sweep(spec: SweepSpec, out: str | os.PathLike, *, workers: int | None = None,
              scheduler: str | None = None, client=None, resume: bool = False, warm: bool = False,
              progress: bool = True, stop_after: int | None = None) -> xr.Dataset | None:
    """Run every unfinished point of ``spec``, write each as it finishes, then the combined file ``out``.

    Parameters
    ----------
    spec : SweepSpec
    out : path
        The combined NetCDF file; the point files go to :func:`points_dir` ``(out)``.
    workers : int, optional
        Run on a new dask.distributed LocalCluster of this many single-threaded worker processes.
    scheduler : str, optional
        Run on the Dask scheduler at this address (checked before any solve).
    client : distributed.Client, optional
        Run on this client's cluster.
    resume : bool
        Continue a sweep whose points directory exists: only the points without a file are solved.
    warm : bool
        Warm starts along the first axis (see the module docstring).
    progress : bool
        The progress line on stderr.
    stop_after : int, optional
        Stop after this many points were written in this call, without the combined file (what a crash
        leaves; for tests).

    Returns
    -------
    xarray.Dataset or None
        The combined dataset (None after ``stop_after``).

    Raises
    ------
    SweepError
        A points directory of another sweep, or an existing one without ``resume``; an unreachable scheduler.
    """
    from .io import check_writable

    out = Path(out)
    try:
        check_writable(out)
    except OSError as err:
        raise SweepError(str(err)) from None
    if scheduler is not None and client is None:
        client = check_scheduler(scheduler)  # before anything is written
    pdir = prepare(spec, out, warm, resume)
    pts = spec.points()
    path_of = {p.index: pdir / f"{p.index}.nc" for p in pts}
    done = {i for i, p in path_of.items() if p.exists()}
    todo = [p for p in pts if p.index not in done]
    payload = {p.index: {"index": p.index, "scene": s.to_json(), "config": c.to_json(),
                         "seed": spec.seed_of(p), "values": json.dumps(p.values)}
               for p in todo for s, c in [spec.scene_config(p)]}
    show = _Progress(len(pts), len(done)) if progress else None
    failed = 0
    written = 0

    def finished(ds: xr.Dataset) -> bool:
        nonlocal failed, written
        _write_point(ds, path_of[int(ds.attrs["sweep_index"])])
        written += 1
        failed += ds.attrs.get("status") == "failed"
        return stop_after is not None and written >= stop_after

    if todo and (workers is not None or client is not None):
        own_cluster = None
        if client is None:
            own_cluster, client = _local_cluster(workers)
        try:
            import distributed

            futures: dict[int, Any] = {}
            for p in todo:
                pred = spec.predecessor(p) if warm else None
                arg = None if pred is None else (_read_point(path_of[pred]) if pred in done else futures[pred])
                futures[p.index] = client.submit(solve_point, payload[p.index], arg,
                                                 key=f"edwards-sweep-{os.getpid()}-{id(futures)}-{p.index}",
                                                 pure=False)
            n_done = len(done)
            stop = False
            for fut in distributed.as_completed(list(futures.values())):
                ds = fut.result()
                n_done += 1
                stop = finished(ds)
                if show:
                    show.update(done=n_done, running=min(len(pts) - n_done, _n_workers(client)), failed=failed)
                if stop:
                    break
            for fut in futures.values():
                fut.release()
            if stop:
                return None
        finally:
            if own_cluster is not None:
                client.close()
                own_cluster.close()
    else:
        n_done = len(done)
        for p in todo:
            pred = spec.predecessor(p) if warm else None
            if show:
                show.update(done=n_done, running=1, failed=failed)
            ds = solve_point(payload[p.index], None if pred is None else _read_point(path_of[pred]),
                             one_thread=False)
            n_done += 1
            if finished(ds):
                return None
    if show and show.shown != len(pts):  # the last line says all are done (once)
        show.update(done=len(pts), running=0, failed=failed, force=True)
    combined = combine(spec, [_read_point(path_of[p.index]) for p in pts], warm=warm)
    from .io import write

    write(combined, out)
    with xr.open_dataset(out, engine="netcdf4") as ds:  # what the file holds (strings come back as str)
        return ds.load()


def _n_workers(client) -> int:
    try:
        return max(len(client.scheduler_info().get("workers", {})), 1)
    except Exception:  # noqa: BLE001 - only the progress line uses it
        return 1


# -- figures --------------------------------------------------------------------------------------------
STATUS_CODES = {"converged": 0, "stress-target-missed": 1, "not-converged": 2, "interrupted": 3, "failed": 4,
                "pending": 5}


def plot_sweep(ds: xr.Dataset, outdir: str | os.PathLike) -> list[Path]:
    """``status_map.png``: the status of every point over the first two axes (one panel per value of the
    others), each cell labelled with its iterations; ``pf0_map.png``: P_f at the first bin.

    A one-axis sweep or a list is drawn over the point index.
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap

    from .plots import new_figure, save_figure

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
