"""The sweep specification: its fields, its points, their seeds; checked completely before any solve."""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, fields
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from ..config import GridSpec, SolverConfig
from ..errors import ConfigError, SceneError, SweepError
from ..scene import Fabric, Scene, Stress

#: the keys of a sweep specification
SPEC_KEYS = ("description", "scene", "config", "seed", "seeds", "axes", "points", "outputs", "refused")

#: how the points are seeded (:meth:`SweepSpec.seed_of`)
SEED_MODES = ("index", "replica", "value")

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
    seeds : {"index", "replica", "value"}
        How points are seeded (:meth:`seed_of`).
    outputs : tuple of str
        Requested outputs (:data:`edwards_full.sweep.outputs.OUTPUTS`).
    refused : {"error", "keep"}
        What a point the scene, the settings or the method refuse does: refuse the sweep, or be kept
        as a failed point; ``refused_points`` holds the kept ones as (index, error class, message).
    """

    scene: dict
    config: dict
    seed: int
    fields: tuple[str, ...]
    values: tuple[tuple, ...]
    grid: bool = True
    description: str = ""
    seeds: str = "index"
    #: names of :data:`edwards_full.sweep.outputs.OUTPUTS` each point also computes from its Solution
    outputs: tuple[str, ...] = ()
    #: ``"keep"``: a point the scene, the settings or the method refuse is kept as a failed point (its
    #: error class and message) instead of refusing the sweep; ``refused_points`` holds them
    refused: str = "error"
    refused_points: tuple[tuple[int, str, str], ...] = ()

    def seed_of(self, point: Point) -> int:
        """The point's seed: :func:`point_seed` of its index, or with ``seeds = "replica"`` of its position on
        the ``seed`` axis (common random numbers: every point of one replica draws the same grains and
        candidates whatever the other fields, as a study of one field's effect wants), or with
        ``seeds = "value"`` the value of its ``seed`` field itself, the root seed ``solve(seed=...)`` and
        ``edwards-full solve --seed`` take (common random numbers too; a sweep point is then the very
        solve of that command, as a study that predates the sweeps published)."""
        if self.seeds == "value":
            return int(point.values["seed"])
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
    def refusal(self, point: Point) -> tuple[str, str] | None:
        """(error class, message) of a point kept refused (``refused = "keep"``), else None."""
        for index, cls, message in self.refused_points:
            if index == point.index:
                return cls, message
        return None

    def scene_json(self, point: Point) -> str:
        """The point's scene as JSON, for a point refused too (its own scene where that stands, else the
        base scene)."""
        try:
            return Scene.from_dict(self._dicts(point)[0]).to_json()
        except SceneError:
            return Scene.from_dict(self.scene).to_json()

    def _dicts(self, point: Point) -> tuple[dict, dict]:
        """The point's scene and settings as dicts (the base with the point's fields set)."""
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
        return scene, config

    def scene_config(self, point: Point) -> tuple[Scene, SolverConfig]:
        """The point's scene and settings; SceneError / ConfigError as they refuse a value."""
        scene, cfg = self._dicts(point)
        sc = Scene.from_dict(scene)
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
        if self.outputs:
            body["outputs"] = list(self.outputs)
        if self.refused != "error":
            body["refused"] = self.refused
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
    from ..solver import check_method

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
    if seeds not in SEED_MODES:
        raise SweepError(f"{where}: seeds must be 'index' (each point its own), 'replica' (one per value of the "
                         f"seed axis) or 'value' (the seed axis' values are the solves' seeds), got {seeds!r}")
    if seeds in ("replica", "value"):
        if "seed" not in names:
            raise SweepError(f"{where}: seeds = {seeds!r} needs a seed axis (the replicas)")
        col = (values[names.index("seed")] if grid else [row[names.index("seed")] for row in values])
        if (seeds == "value" or not grid) and not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                                      for s in col):
            raise SweepError(f"{where}: seeds = {seeds!r} needs integer seed values >= 0, got {list(col)!r}")
    from .outputs import OUTPUTS

    outputs = data.get("outputs", [])
    if not isinstance(outputs, list) or not all(isinstance(o, str) for o in outputs):
        raise SweepError(f"{where}: outputs must be a list of names ({', '.join(OUTPUTS)})")
    bad = [o for o in outputs if o not in OUTPUTS]
    if bad or len(set(outputs)) != len(outputs):
        raise SweepError(f"{where}: unknown or repeated output(s) {bad or outputs}; choose from {', '.join(OUTPUTS)}")
    refused = data.get("refused", "error")
    if refused not in ("error", "keep"):
        raise SweepError(f"{where}: refused must be 'error' (a point the scene or settings refuse refuses the "
                         f"sweep) or 'keep' (it is kept as a failed point), got {refused!r}")
    spec = SweepSpec(scene, config, seed, tuple(names), tuple(values), grid, str(data.get("description", "")),
                     seeds, tuple(outputs), refused)
    kept = []
    for pt in spec.points():  # every value and every rule of the method, before any work
        try:
            sc, cfg = spec.scene_config(pt)
            check_method(sc, cfg)
        except (SceneError, ConfigError) as err:
            if refused == "keep":
                kept.append((pt.index, type(err).__name__, str(err)))
                continue
            raise SweepError(f"{where}: point {pt.index} ({spec.point_label(pt)}): {err}") from None
    if kept:
        from dataclasses import replace

        spec = replace(spec, refused_points=tuple(kept))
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


