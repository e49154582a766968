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
:data:`TIMING_VARIABLES` (and the measured requested outputs: the file's ``timing_variables``).

A specification may also name ``outputs`` (:data:`edwards_full.sweep.outputs.OUTPUTS`: values computed
from each point's Solution where it is solved, e.g. ``P_f_pooled``, the pooled grains' histogram),
``"seeds": "value"`` (the seed axis' value is the solve's root seed) and ``"refused": "keep"`` (a point
the scene, the settings or the method refuse is a failed point with its ``error``, not a refused sweep).

Modules: :mod:`.spec` (the specification, its points and seeds), :mod:`.point` (one point's solve and
file), :mod:`.outputs` (requested outputs), :mod:`.collect` (point files -> one Dataset), :mod:`.run`
(executors, resume, warm starts, progress), :mod:`.plot` (``--figures``).
"""
from __future__ import annotations

from .collect import _point_values, _scalar_names, collect, combine
from .plot import STATUS_CODES, plot_sweep
from .point import _read_point, _start_of, _threads, _write_point, solve_point
from .run import _coarse_ranks, _local_cluster, _n_workers, _Progress, check_scheduler, prepare, run_sweep, solve_order
from .spec import (FIELDS, SPEC_KEYS, TIMING_VARIABLES, Point, SweepSpec, _dim_name, _is_number, load_spec, parse_spec,
                   point_seed, points_dir)

__all__ = ["SweepSpec", "Point", "load_spec", "parse_spec", "point_seed", "run_sweep", "solve_point",
           "combine", "collect", "prepare", "points_dir", "TIMING_VARIABLES", "SPEC_KEYS", "plot_sweep", "check_scheduler"]
