"""Measured contact forces as data: one :class:`Contacts` object and its readers.

A physicist's forces come from a DEM code or from photoelastic disks; this module brings them in
so that :mod:`edwards_full.compare` can hold them against a solution.  Per contact it keeps the
force magnitude, the contact angle where known (the direction from grain ``i`` to grain ``j``, in
radians), the two grain ids and a packing id; per grain the coordination number follows from the
ids.  Readers:

- **CSV** (:func:`read_csv`): a header line, then one contact a line; ``#`` lines are comments.
  Columns: ``f`` alone, or ``fx,fy`` (the force on grain ``i`` from grain ``j``: a repulsive
  contact pushes ``i`` away from ``j``, so the contact angle is ``atan2(-fy, -fx)``), or
  ``f,theta`` (theta in radians, in [-pi, 2 pi]); optional ``i,j`` (grain ids) and ``packing``.
- **LAMMPS local dump** (:func:`read_lammps_dump`): what ``dump local`` writes from ``compute
  pair/local`` (and ``compute property/local patom1 patom2`` for the ids).  Columns are found by
  name: ``force`` or ``f``, or ``fx`` and ``fy``; ``patom1``/``i``/``id1`` and ``patom2``/``j``/
  ``id2`` (name them with ``dump_modify ID colname c_2[2] force ...``), or by an explicit mapping
  ``columns={"f": "c_2[2]", "i": "c_1[1]", "j": "c_1[2]"}``.  Every snapshot is one packing.
- **NetCDF** (:func:`read_netcdf`): the package's own contact files (``edwards-full packings``
  writes them; names in docs/FORMAT.md, "The contact file").

:func:`read` picks the reader by the file's first bytes.  A file that cannot be read as forces
raises :class:`~edwards_full.errors.ContactsError` with one line naming the problem (missing
column, negative or non-finite force, empty file, angle out of range, a dump without the force
column); the command line turns it into exit status 2 before anything is written.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from .errors import ContactsError

__all__ = ["Contacts", "read", "read_csv", "read_lammps_dump", "read_netcdf", "SUBSETS", "PACKING_FIELDS",
           "ContactsError"]

#: the contact subsets of ``compare --subset``: every contact; contacts on grains of four contacts
#: (a contact counted once per z = 4 grain it touches); contacts whose two grains both have four
SUBSETS = ("all", "z4", "z4-pairs")

#: per-packing fields a contact file may hold (the schema's "The contact file" names them)
PACKING_FIELDS = ("pressure", "pressure_target", "pressure_error", "stress_xx", "stress_yy", "stress_xy",
                  "Z", "packing_fraction", "rattler_fraction", "n_grains", "n_contacts", "force_balance",
                  "seed", "box_x", "box_y", "n_minimisations", "packing_seconds")

_THETA_RANGE = (-math.pi, 2.0 * math.pi)
_ALIASES = {"f": ("f", "force", "fmag"), "fx": ("fx",), "fy": ("fy",), "theta": ("theta", "angle"),
            "i": ("i", "patom1", "id1", "atom1"), "j": ("j", "patom2", "id2", "atom2"), "packing": ("packing",)}


@dataclass(frozen=True)
class Contacts:
    """Contact forces of one or more packings.

    Attributes
    ----------
    force : ndarray of float, shape (n,)
        Force magnitude per contact (>= 0, finite), in the file's units.
    theta : ndarray of float, shape (n,)
        Contact angle (direction from grain ``i`` to grain ``j``) in [0, 2 pi); NaN where unknown.
    i, j : ndarray of int, shape (n,)
        Grain ids of the two grains (-1 where unknown); unique within a packing.
    packing : ndarray of int, shape (n,)
        Packing id of each contact (0 where the file has one packing).
    meta : dict of str -> ndarray, each of shape (n_packings,)
        Per-packing fields (:data:`PACKING_FIELDS`), in the order of :attr:`packing_ids`.
    attrs : dict
        What the file says about itself (engine, protocol, redrawn packings, ...).
    source : str
        Where the contacts came from (a path, or "memory").
    """

    force: np.ndarray
    theta: np.ndarray
    i: np.ndarray
    j: np.ndarray
    packing: np.ndarray
    meta: Mapping[str, np.ndarray] = field(default_factory=dict)
    attrs: Mapping[str, object] = field(default_factory=dict)
    source: str = "memory"

    def __post_init__(self) -> None:
        n = np.asarray(self.force).shape[0] if np.ndim(self.force) == 1 else -1
        force = np.asarray(self.force, dtype=float)
        if force.ndim != 1:
            raise ContactsError(f"{self.source}: forces must be one value per contact")
        theta = np.full(n, np.nan) if self.theta is None else np.asarray(self.theta, dtype=float)
        i = np.full(n, -1, np.int64) if self.i is None else np.asarray(self.i, dtype=np.int64)
        j = np.full(n, -1, np.int64) if self.j is None else np.asarray(self.j, dtype=np.int64)
        packing = np.zeros(n, np.int64) if self.packing is None else np.asarray(self.packing, dtype=np.int64)
        for name, a in (("theta", theta), ("i", i), ("j", j), ("packing", packing)):
            if a.shape != force.shape:
                raise ContactsError(f"{self.source}: {name} has {a.size} values for {n} contacts")
        _check_forces(force, self.source)
        known = np.isfinite(theta)
        if np.any(~known & ~np.isnan(theta)):
            raise ContactsError(f"{self.source}: a contact angle is infinite")
        if known.any() and (theta[known].min() < _THETA_RANGE[0] or theta[known].max() > _THETA_RANGE[1]):
            bad = theta[known][(theta[known] < _THETA_RANGE[0]) | (theta[known] > _THETA_RANGE[1])][0]
            raise ContactsError(f"{self.source}: contact angle {bad:g} out of range [-pi, 2 pi] (radians expected)")
        theta = np.where(known, np.mod(theta, 2.0 * np.pi), np.nan)
        ids = np.unique(packing)
        for k, v in self.meta.items():
            if k not in PACKING_FIELDS:
                raise ContactsError(f"{self.source}: unknown per-packing field {k!r}")
            if np.asarray(v).shape != ids.shape:
                raise ContactsError(f"{self.source}: per-packing field {k} has {np.size(v)} values "
                                    f"for {ids.size} packings")
        for name, a in (("force", force), ("theta", theta), ("i", i), ("j", j), ("packing", packing)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "meta", {k: np.asarray(v) for k, v in self.meta.items()})
        object.__setattr__(self, "attrs", dict(self.attrs))

    # -- what the contacts know ----------------------------------------------------------------------
    @property
    def n(self) -> int:
        return int(self.force.size)

    @property
    def packing_ids(self) -> np.ndarray:
        """The packings' ids, sorted (the order of :attr:`meta`)."""
        return np.unique(self.packing)

    @property
    def n_packings(self) -> int:
        return int(self.packing_ids.size)

    @property
    def has_angles(self) -> bool:
        return bool(np.isfinite(self.theta).all()) and self.n > 0

    @property
    def has_ids(self) -> bool:
        return bool((self.i >= 0).all() and (self.j >= 0).all()) and self.n > 0

    def coordination(self) -> tuple[np.ndarray, np.ndarray]:
        """Coordination numbers of the two grains of every contact.

        Returns
        -------
        z_i, z_j : ndarray of int, shape (n,)
            Contacts of grain ``i`` (``j``) in its packing.

        Raises
        ------
        ContactsError
            If the grain ids are unknown.
        """
        if not self.has_ids:
            raise ContactsError(f"{self.source}: the coordination needs the grain ids i and j of every contact")
        key_i, key_j = self._grain_keys()
        keys, counts = np.unique(np.concatenate([key_i, key_j]), return_counts=True)
        return counts[np.searchsorted(keys, key_i)], counts[np.searchsorted(keys, key_j)]

    def _grain_keys(self) -> tuple[np.ndarray, np.ndarray]:
        span = int(max(self.i.max(), self.j.max())) + 1
        return self.packing * span + self.i, self.packing * span + self.j

    def coordination_distribution(self, z_max: int = 12) -> np.ndarray:
        """P(z): fraction of grains with z contacts, z = 0..z_max (grains without contacts are not seen).

        Returns
        -------
        ndarray, shape (z_max + 1,)
        """
        self.coordination()  # raises, naming the problem, without grain ids
        key_i, key_j = self._grain_keys()
        _, counts = np.unique(np.concatenate([key_i, key_j]), return_counts=True)
        return np.bincount(np.minimum(counts, z_max), minlength=z_max + 1) / counts.size

    def grain_angles(self, z: int = 4) -> np.ndarray:
        """The contact angles of every grain with ``z`` contacts, sorted counter-clockwise.

        Returns
        -------
        ndarray, shape (n_grains_with_z, z)
            Angles in [0, 2 pi) of the directions from the grain to its neighbours.
        """
        if not (self.has_ids and self.has_angles):
            raise ContactsError(f"{self.source}: the grains' angles need the grain ids and the contact angles")
        key_i, key_j = self._grain_keys()
        keys = np.concatenate([key_i, key_j])
        ang = np.concatenate([self.theta, np.mod(self.theta + np.pi, 2.0 * np.pi)])  # seen from j: reversed
        order = np.lexsort((ang, keys))
        keys, ang = keys[order], ang[order]
        uniq, start, counts = np.unique(keys, return_index=True, return_counts=True)
        sel = start[counts == z]
        return ang[sel[:, None] + np.arange(z)[None, :]]

    def subset(self, name: str = "all") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The forces of a contact subset (:data:`SUBSETS`), with their packing and angle.

        ``z4`` counts a contact once per grain of four contacts it touches (the theory's P_f is over
        the contacts of grains); ``z4-pairs`` keeps each contact whose two grains both have four, once.

        Returns
        -------
        force, theta, packing : ndarray, shape (m,)
        """
        if name not in SUBSETS:
            raise ContactsError(f"unknown subset {name!r}; choose {', '.join(SUBSETS)}")
        if name == "all":
            return self.force, self.theta, self.packing
        z_i, z_j = self.coordination()
        if name == "z4-pairs":
            keep = (z_i == 4) & (z_j == 4)
            return self.force[keep], self.theta[keep], self.packing[keep]
        a, b = z_i == 4, z_j == 4
        return (np.concatenate([self.force[a], self.force[b]]),
                np.concatenate([self.theta[a], np.mod(self.theta[b] + np.pi, 2.0 * np.pi)]),
                np.concatenate([self.packing[a], self.packing[b]]))

    def normalised(self, name: str = "all") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`subset` with each packing's forces divided by their mean: f = F / <F>.

        Per packing, so that packings at slightly different pressures pool into one law of f.

        Returns
        -------
        f, theta, packing : ndarray, shape (m,)
        """
        force, theta, packing = self.subset(name)
        if force.size == 0:
            raise ContactsError(f"{self.source}: no contacts in subset {name!r}")
        ids, inv = np.unique(packing, return_inverse=True)
        mean = np.bincount(inv, weights=force) / np.bincount(inv)
        if np.any(mean <= 0):
            raise ContactsError(f"{self.source}: a packing's forces are all zero (cannot normalise by the mean)")
        return force / mean[inv], theta, packing

    def angle_moments(self) -> tuple[float, float]:
        """Fit of the contact-angle law to 1 + epsilon cos 2(theta - phi), by its second moments.

        <cos 2 theta> = (epsilon / 2) cos 2 phi and <sin 2 theta> = (epsilon / 2) sin 2 phi for that density,
        so epsilon = 2 |<e^{2 i theta}>| and phi = arg <e^{2 i theta}> / 2 (in (-pi/2, pi/2]).

        Returns
        -------
        epsilon, phi : float
        """
        if not self.has_angles:
            raise ContactsError(f"{self.source}: the angle law needs the contact angles")
        m = np.mean(np.exp(2j * self.theta))
        return float(2.0 * abs(m)), float(0.5 * np.angle(m))

    # -- files ----------------------------------------------------------------------------------------
    def to_dataset(self):
        """The contact file as an :class:`xarray.Dataset` (names from :mod:`edwards_full.schema`)."""
        import xarray as xr

        from . import provenance
        from .schema import variable

        v = {"force": variable("force", self.force), "theta": variable("theta", self.theta),
             "grain_i": variable("grain_i", self.i.astype(np.int32)),
             "grain_j": variable("grain_j", self.j.astype(np.int32)),
             "packing_index": variable("packing_index", self.packing.astype(np.int32))}
        coords = {"packing": variable("packing", self.packing_ids.astype(np.int32))}
        for k, a in self.meta.items():
            v[k] = variable(k, a)
        made = provenance.made_by(provenance.api_call("Contacts.to_dataset", f"<{self.n_packings} packings>"))
        # the provenance of the file written now: it replaces any carried over from a file read back
        attrs = {"Conventions": "CF-1.8", "title": "edwards_full contact forces",
                 **provenance.attrs(made, compiled=False), "edwards_full_contacts": 1,
                 "n_contacts": self.n, "n_packings": self.n_packings}
        attrs.update({k: val for k, val in self.attrs.items() if k not in attrs})
        return xr.Dataset(v, coords=coords, attrs=attrs)

    def to_netcdf(self, path: str | os.PathLike) -> Path:
        """Write the contact file atomically, compressed (zlib, float32 forces and angles)."""
        from .io import write

        ds = self.to_dataset()
        enc = {name: {"zlib": True, "complevel": 5} for name in ds.data_vars}
        for name in ("force", "theta"):
            enc[name]["dtype"] = "float32"  # relative 6e-8: far below anything a force law resolves
        return write(ds, path, encoding=enc)


def _check_forces(force: np.ndarray, source: str) -> None:
    if force.size == 0:
        raise ContactsError(f"{source}: no contacts (empty file)")
    if not np.all(np.isfinite(force)):
        k = int(np.flatnonzero(~np.isfinite(force))[0])
        raise ContactsError(f"{source}: contact {k} has a non-finite force ({force[k]})")
    if np.any(force < 0):
        k = int(np.flatnonzero(force < 0)[0])
        raise ContactsError(f"{source}: contact {k} has a negative force ({force[k]:g}); give magnitudes")


# -- readers ---------------------------------------------------------------------------------------
def read(path: str | os.PathLike, columns: Mapping[str, str] | None = None) -> Contacts:
    """Read a contact file: NetCDF, LAMMPS local dump or CSV, chosen by the first bytes.

    Parameters
    ----------
    path : path
    columns : mapping, optional
        For a LAMMPS dump: which dump column is ``f`` (or ``fx``, ``fy``), ``i``, ``j``.

    Raises
    ------
    ContactsError
        One line naming the problem.
    """
    p = Path(path)
    if not p.exists():
        raise ContactsError(f"{p}: no such file")
    if p.is_dir():
        raise ContactsError(f"{p} is a directory, not a contact file")
    head = p.open("rb").read(64)
    if head[:3] == b"CDF" or head[:4] == b"\x89HDF":
        return read_netcdf(p)
    if head.lstrip().startswith(b"ITEM:"):
        return read_lammps_dump(p, columns)
    return read_csv(p)


def _find(names: list[str], key: str, explicit: Mapping[str, str] | None) -> int | None:
    if explicit and key in explicit:
        if explicit[key] not in names:
            raise ContactsError(f"column {explicit[key]!r} (given for {key}) is not in the header "
                                f"({' '.join(names)})")
        return names.index(explicit[key])
    lower = [n.lower() for n in names]
    for alias in _ALIASES[key]:
        if alias in lower:
            return lower.index(alias)
    return None


def _from_table(table: np.ndarray, names: list[str], source: str, explicit=None, lammps: bool = False,
                packing: np.ndarray | None = None) -> Contacts:
    col = {k: _find(names, k, explicit) for k in _ALIASES}
    if col["f"] is None and (col["fx"] is None or col["fy"] is None):
        what = ("no force column: name it force (dump_modify ID colname c_N[k] force) or fx and fy, "
                "or give the column mapping") if lammps else "no force column: the header needs f, or fx and fy"
        raise ContactsError(f"{source}: {what} (header: {' '.join(names)})")
    if (col["i"] is None) != (col["j"] is None):
        raise ContactsError(f"{source}: grain ids need both columns i and j")
    theta = None
    force = table[:, col["f"]] if col["f"] is not None else None
    if col["fx"] is not None and col["fy"] is not None:
        fx, fy = table[:, col["fx"]], table[:, col["fy"]]
        if force is None:
            force = np.hypot(fx, fy)
        # fx, fy: the force on grain i from grain j; repulsion points from j to i, so the contact angle
        # (from i to j) is that of -F; a zero force has no direction (NaN)
        theta = np.where(np.hypot(fx, fy) > 0, np.mod(np.arctan2(-fy, -fx), 2 * np.pi), np.nan)
    if lammps and col["f"] is not None and np.any(force < 0):
        # pair/local's force is positive for repulsion and negative for attraction, which frictionless
        # repulsive grains cannot carry
        k = int(np.flatnonzero(force < 0)[0])
        raise ContactsError(f"{source}: entry {k} has a negative (attractive) force {force[k]:g}")
    if col["theta"] is not None:
        theta = table[:, col["theta"]]
    i = table[:, col["i"]] if col["i"] is not None else None
    j = table[:, col["j"]] if col["j"] is not None else None
    if col["packing"] is not None:
        packing = table[:, col["packing"]]
    for name, a in (("i", i), ("j", j), ("packing", packing)):
        if a is not None and (not np.all(np.isfinite(a)) or np.any(a != np.round(a)) or np.any(a < 0)):
            raise ContactsError(f"{source}: column {name} must hold non-negative integers")
    return Contacts(force, theta, i, j, packing, source=source)


def read_csv(path: str | os.PathLike) -> Contacts:
    """Read a CSV of contacts (header ``f`` | ``fx,fy`` | ``f,theta``, optional ``i,j,packing``).

    Raises
    ------
    ContactsError
    """
    p = Path(path)
    src = str(p)
    try:
        lines = [ln.strip() for ln in p.read_text().splitlines()]
    except UnicodeDecodeError:
        raise ContactsError(f"{src} is not a text CSV file (nor NetCDF, nor a LAMMPS dump)") from None
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise ContactsError(f"{src}: no contacts (empty file)")
    names = [n.strip() for n in lines[0].split(",")]
    if any(_is_number(n) for n in names):
        raise ContactsError(f"{src}: the first line must be a header naming the columns (f, or fx,fy, or f,theta)")
    known = {a for v in _ALIASES.values() for a in v}
    unknown = [n for n in names if n.lower() not in known]
    if unknown:
        raise ContactsError(f"{src}: unknown column(s) {', '.join(unknown)} (expected f, fx, fy, theta, i, j, packing)")
    rows = lines[1:]
    if not rows:
        raise ContactsError(f"{src}: no contacts (a header and no rows)")
    table = np.empty((len(rows), len(names)))
    for k, ln in enumerate(rows):
        cells = ln.split(",")
        if len(cells) != len(names):
            raise ContactsError(f"{src}: line {k + 2} has {len(cells)} fields, the header {len(names)}")
        try:
            table[k] = [float(c) for c in cells]
        except ValueError:
            raise ContactsError(f"{src}: line {k + 2} holds a value that is not a number: {ln!r}") from None
    return _from_table(table, names, src)


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def read_lammps_dump(path: str | os.PathLike, columns: Mapping[str, str] | None = None) -> Contacts:
    """Read a LAMMPS ``dump local`` file: every snapshot one packing.

    Parameters
    ----------
    path : path
    columns : mapping, optional
        Dump column of ``f`` (or ``fx`` and ``fy``), ``i``, ``j`` where the header does not name them.

    Raises
    ------
    ContactsError
    """
    p = Path(path)
    src = str(p)
    lines = p.read_text().splitlines()
    tables, names, k, snap = [], None, 0, []
    while k < len(lines):
        ln = lines[k].strip()
        if ln.startswith("ITEM: NUMBER OF ENTRIES"):
            try:
                count = int(lines[k + 1])
            except (IndexError, ValueError):
                raise ContactsError(f"{src}: line {k + 2}: NUMBER OF ENTRIES is not an integer") from None
            k += 2
            continue
        if ln.startswith("ITEM: ENTRIES"):
            these = ln.split()[2:]
            if names is not None and these != names:
                raise ContactsError(f"{src}: line {k + 1}: the columns change between snapshots")
            names = these
            try:
                block = np.array([[float(c) for c in lines[k + 1 + r].split()] for r in range(count)]).reshape(
                    count, len(names))
            except (IndexError, ValueError):
                raise ContactsError(f"{src}: snapshot {len(tables)} has fewer than its {count} entries "
                                    f"of {len(names)} numbers") from None
            tables.append(block)
            snap.append(np.full(count, len(tables) - 1))
            k += 1 + count
            continue
        k += 1
    if names is None:
        raise ContactsError(f"{src}: no 'ITEM: ENTRIES' section (not a LAMMPS local dump)")
    table = np.concatenate(tables) if tables else np.empty((0, len(names)))
    if table.shape[0] == 0:
        raise ContactsError(f"{src}: no contacts (empty file)")
    return _from_table(table, names, src, columns, lammps=True, packing=np.concatenate(snap))


def read_netcdf(path: str | os.PathLike) -> Contacts:
    """Read the package's own contact file (``edwards-full packings``).

    Raises
    ------
    ContactsError
    """
    import xarray as xr

    p = Path(path)
    try:
        ds = xr.open_dataset(p, engine="netcdf4")
        ds.load()
        ds.close()
    except Exception as err:  # netCDF4 raises OSError, xarray ValueError, ...
        raise ContactsError(f"{p} is not a NetCDF file readable by xarray ({type(err).__name__}: {err})") from None
    if "force" not in ds:
        raise ContactsError(f"{p} is not an edwards_full contact file: no variable force")
    get = (lambda name: ds[name].values if name in ds else None)
    meta = {k: ds[k].values for k in PACKING_FIELDS if k in ds}
    attrs = {k: v for k, v in ds.attrs.items() if k not in ("Conventions", "title", "source")}
    return Contacts(ds["force"].values.astype(float), get("theta"), get("grain_i"), get("grain_j"),
                    get("packing_index"), meta=meta, attrs=attrs, source=str(p))
