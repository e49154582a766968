"""Jammed packings from LAMMPS: ``edwards-full packings`` (the optional extra ``[dem]``).

Generating packings is not this package's job: it drives the engine the field trusts.  The
protocol is O'Hern et al. (PRE 68, 011306, 2003): 2D, periodic, bidisperse 50:50 disks of
diameters 1 and 1.4, frictionless harmonic repulsion (force k (d_ij - r) on overlap, k = 1, so
forces and pressures are in units of the spring constant times / over the small diameter), a
uniformly random start, energy minimisation to the target pressure, rattlers (fewer than three
contacts) removed recursively.

How the target is reached, and why: conjugate gradients (LAMMPS ``min_style cg`` with the
quadratic line search, which works on forces and so stays accurate where energies are 1e-10) at
a fixed box, and a secant search on the packing fraction between minimisations (an affine
rescale of positions and box).  ``fix box/relax`` with CG stops short of the target pressure near
jamming (about 24 % short at p = 1e-4 on 1024 disks), and FIRE at fixed box reaches the same
packings 20-40 times slower at p = 1e-5 (98-138 s against 2.6-4.4 s per N = 1000 packing, measured
in an earlier session); FIRE is kept as the fallback when CG stops before the force tolerance.
Pressure p(phi) is close to linear above jamming (harmonic disks), so the secant converges in a
few steps; an unjammed state (p = 0) brackets the search from below and the step bisects.

``--stress-ratio R`` targets sigma_xx / sigma_yy = R at the same mean pressure: an outer secant on
the box aspect ln(L_x / L_y) (a pure-shear ramp, capped per step), with the pressure secant inside
at every aspect.  Frictionless packings yield at a small stress ratio; where the ratio cannot be
reached the packing fails its check and is redrawn (and counted).

Every packing is checked before it is kept (the checks are in the file): the largest net force
on a non-rattler grain below ``force_tol`` (1e-6) of the mean contact force, the pressure (each
principal stress for a ratio) within ``pressure_tol`` (1 %) of its target, and Z after rattler
removal.  A packing that fails is redrawn with the next seed; the output says how many were.

LAMMPS is the ``lammps`` module of the package registry; its shared library links against
``libmpi.so.12``, loaded here from the ``mpich`` wheel (``ctypes.CDLL(..., RTLD_GLOBAL)``) before
``import lammps``.
"""
from __future__ import annotations

import ctypes
import glob
import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .contacts import Contacts
from .errors import PackingError

__all__ = ["PackingProtocol", "Packing", "make_packing", "make_packings", "load_lammps", "contacts_of",
           "remove_rattlers", "lammps_version"]

DIAMETERS = (1.0, 1.4)
SPRING = 1.0
_LAMMPS = None


def load_lammps():
    """The ``lammps`` module, its MPI library loaded first.

    Raises
    ------
    PackingError
        If ``lammps`` or ``mpich`` is not installed (``pip install 'edwards_full[dem]'``).
    """
    global _LAMMPS
    if _LAMMPS is not None:
        return _LAMMPS
    cands = [os.path.join(sys.prefix, "lib", "libmpi.so.12")]
    try:
        import mpich  # noqa: F401  (the wheel may expose its location)

        cands += glob.glob(os.path.join(os.path.dirname(mpich.__file__), "**", "libmpi.so.12"), recursive=True)
    except ImportError:
        pass
    for c in cands:
        if os.path.exists(c):
            ctypes.CDLL(c, mode=ctypes.RTLD_GLOBAL)
            break
    try:
        import lammps
    except (ImportError, OSError) as err:
        raise PackingError(f"LAMMPS is not importable ({err}); install the extra: pip install "
                           "'edwards_full[dem]' (lammps, mpich)") from None
    _LAMMPS = lammps
    return lammps


def lammps_version() -> str:
    lmp = _new_lammps()
    try:
        return f"LAMMPS {lmp.version()}"
    finally:
        lmp.close()


def _new_lammps():
    lammps = load_lammps()
    try:
        return lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    except Exception as err:  # the shared library failed to start
        raise PackingError(f"LAMMPS did not start: {err}") from None


@dataclass(frozen=True)
class PackingProtocol:
    """The protocol's parameters (all written into the output file).

    Parameters
    ----------
    n_grains : int
        Disks per packing (even: 50:50).
    pressure : float
        Target pressure (sigma_xx + sigma_yy)/2, units of the spring constant.
    stress_ratio : float
        Target sigma_xx / sigma_yy (1: isotropic).
    pressure_tol : float
        Relative tolerance of the pressure (each principal stress for a ratio).
    force_tol : float
        Largest net force on a non-rattler grain over the mean contact force.
    phi_start : float
        Packing fraction of the random start (above jamming, about 0.84).
    max_steps : int
        Cap on minimiser iterations per packing (all minimisations together).
    """

    n_grains: int = 1000
    pressure: float = 1e-4
    stress_ratio: float = 1.0
    pressure_tol: float = 0.01
    force_tol: float = 1e-6
    phi_start: float = 0.86
    max_steps: int = 1_000_000

    def __post_init__(self) -> None:
        if not isinstance(self.n_grains, int) or self.n_grains < 16 or self.n_grains % 2:
            raise PackingError(f"--grains must be an even integer >= 16, got {self.n_grains}")
        if not (math.isfinite(self.pressure) and 0 < self.pressure <= 0.1):
            raise PackingError(f"--pressure must lie in (0, 0.1] (units of the spring constant), got {self.pressure}")
        if not (math.isfinite(self.stress_ratio) and 0.2 <= self.stress_ratio <= 5):
            raise PackingError(f"--stress-ratio must lie in [0.2, 5], got {self.stress_ratio}")

    @property
    def targets(self) -> tuple[float, float]:
        """(sigma_xx, sigma_yy) targets."""
        r = self.stress_ratio
        return 2 * self.pressure * r / (1 + r), 2 * self.pressure / (1 + r)


@dataclass
class Packing:
    """One packing: its positions, box, contacts (rattlers removed) and its checks."""

    seed: int
    positions: np.ndarray  # (n, 2)
    diameters: np.ndarray  # (n,)
    box: tuple[float, float]
    i: np.ndarray
    j: np.ndarray
    force: np.ndarray
    theta: np.ndarray
    stress: np.ndarray  # (3,) xx, yy, xy
    rattler: np.ndarray  # (n,) bool
    force_balance: float
    n_minimisations: int
    n_steps: int
    seconds: float
    ok: bool = False
    why: str = ""
    checks: dict = field(default_factory=dict)

    @property
    def pressure(self) -> float:
        return float(0.5 * (self.stress[0] + self.stress[1]))

    @property
    def Z(self) -> float:
        kept = (~self.rattler).sum()
        return 2.0 * self.force.size / kept if kept else 0.0

    @property
    def packing_fraction(self) -> float:
        return float(np.pi / 4 * (self.diameters ** 2).sum() / (self.box[0] * self.box[1]))


# -- geometry and statics in numpy (the engine only minimises) --------------------------------------------
def contacts_of(x: np.ndarray, d: np.ndarray, box: tuple[float, float]):
    """Every overlapping pair of a periodic packing, with its force and angle.

    Returns
    -------
    i, j : ndarray of int, shape (m,)
    force : ndarray, shape (m,)
        k (d_ij - r).
    rij : ndarray, shape (m, 2)
        Minimum-image vector from i to j.
    """
    from scipy.spatial import cKDTree

    L = np.asarray(box, dtype=float)
    xw = np.mod(x, L)
    xw[xw >= L] = 0.0
    tree = cKDTree(xw, boxsize=L)
    pairs = tree.query_pairs(r=float(d.max()), output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    rij = xw[j] - xw[i]
    rij -= L * np.round(rij / L)
    r = np.hypot(rij[:, 0], rij[:, 1])
    dij = 0.5 * (d[i] + d[j])
    keep = r < dij
    return i[keep], j[keep], SPRING * (dij[keep] - r[keep]), rij[keep]


def remove_rattlers(n: int, i: np.ndarray, j: np.ndarray, z_min: int = 3) -> np.ndarray:
    """Grains with fewer than ``z_min`` contacts, removed recursively (their contacts too).

    Returns
    -------
    ndarray of bool, shape (n,)
        True for a rattler.
    """
    rattler = np.zeros(n, dtype=bool)
    live = np.ones(i.size, dtype=bool)
    while True:
        z = np.bincount(i[live], minlength=n) + np.bincount(j[live], minlength=n)
        new = (~rattler) & (z < z_min)
        if not new.any():
            return rattler
        rattler |= new
        live &= ~(rattler[i] | rattler[j])


def _statics(x, d, box):
    i, j, f, rij = contacts_of(x, d, box)
    r = np.hypot(rij[:, 0], rij[:, 1])
    n = rij / r[:, None]
    area = box[0] * box[1]
    # compressive stress positive: sigma_ab = (1/A) sum_c f r n_a n_b
    stress = np.array([(f * r * n[:, 0] ** 2).sum(), (f * r * n[:, 1] ** 2).sum(),
                       (f * r * n[:, 0] * n[:, 1]).sum()]) / area
    return i, j, f, n, stress


def _net_force(npart, i, j, f, n):
    net = np.zeros((npart, 2))
    np.add.at(net, i, -f[:, None] * n)  # the force on i from j points from j to i: -n
    np.add.at(net, j, f[:, None] * n)
    return np.hypot(net[:, 0], net[:, 1])


class _Engine:
    """One LAMMPS instance holding one packing: minimise, rescale the box, read positions back."""

    def __init__(self, x: np.ndarray, d: np.ndarray, box: tuple[float, float]):
        self.lmp = _new_lammps()
        self.n = x.shape[0]
        self.d = d
        self.box = tuple(float(b) for b in box)
        small, large = DIAMETERS
        self.lmp.commands_string(f"""
units lj
dimension 2
atom_style atomic
atom_modify map array sort 0 0
boundary p p p
region box block 0 {self.box[0]!r} 0 {self.box[1]!r} -0.5 0.5
create_box 2 box
mass * 1.0
pair_style harmonic/cut
pair_coeff 1 1 {SPRING / 2!r} {small!r}
pair_coeff 1 2 {SPRING / 2!r} {(small + large) / 2!r}
pair_coeff 2 2 {SPRING / 2!r} {large!r}
neighbor 0.3 bin
neigh_modify delay 0 every 1 check yes
fix twod all enforce2d
thermo_style custom step pe fnorm fmax
""")
        pos = np.zeros((self.n, 3))
        pos[:, :2] = x
        types = np.where(d == small, 1, 2)
        self.lmp.create_atoms(self.n, list(range(1, self.n + 1)), types.tolist(), pos.ravel().tolist())
        self.steps = 0
        self.minimisations = 0
        self.last_excess = 1e-3  # (phi - phi_J) / phi of the last secant: 1 / (d ln p / d ln phi)

    def positions(self) -> np.ndarray:
        x = self.lmp.numpy.extract_atom("x")[: self.n, :2]
        ids = self.lmp.numpy.extract_atom("id")[: self.n]
        out = np.empty((self.n, 2))
        out[ids - 1] = x
        return out

    def minimise(self, ftol: float, max_steps: int, style: str = "cg") -> None:
        steps = max(1000, min(max_steps, 200_000))
        line = "min_modify line quadratic norm max" if style == "cg" else "min_modify norm max"
        self.lmp.commands_string(f"min_style {style}\n{line}\nminimize 0.0 {ftol!r} {steps} {10 * steps}")
        self.steps += int(self.lmp.get_thermo("step"))
        self.lmp.command("reset_timestep 0")
        self.minimisations += 1

    def rescale(self, sx: float, sy: float) -> None:
        self.lmp.command(f"change_box all x scale {sx!r} y scale {sy!r} remap units box")
        self.box = (self.box[0] * sx, self.box[1] * sy)

    def close(self) -> None:
        self.lmp.close()


def _measure(eng: _Engine):
    x = eng.positions()
    i, j, f, n, stress = _statics(x, eng.d, eng.box)
    return x, i, j, f, n, stress


def _relax(eng: _Engine, proto: PackingProtocol, p_target: float) -> tuple:
    """Minimise to a force-balanced state (CG, FIRE if CG stops short); returns _measure's tuple and the
    force balance (largest net force on a grain over the mean contact force)."""
    mean_f_guess = max(p_target, 1e-12)
    ftol = 0.05 * proto.force_tol * mean_f_guess
    eng.minimise(ftol, proto.max_steps - eng.steps)
    m = _measure(eng)
    fb = _balance(eng.n, m)
    if fb > proto.force_tol and eng.steps < proto.max_steps:
        eng.minimise(ftol, proto.max_steps - eng.steps, style="fire")
        m = _measure(eng)
        fb = _balance(eng.n, m)
    return m, fb


def _balance(npart, m) -> float:
    x, i, j, f, n, stress = m
    if f.size == 0:
        return 0.0
    return float(_net_force(npart, i, j, f, n).max() / f.mean())


def _secant_pressure(eng: _Engine, proto: PackingProtocol, target: float, aspect_fixed: bool = True):
    """Rescale the box isotropically until the pressure is ``target`` (secant on the packing fraction)."""
    pts = []  # (phi, p)
    lo = None  # largest phi seen unjammed
    for _ in range(40):
        m, fb = _relax(eng, proto, target)
        stress = m[5]
        p = 0.5 * (stress[0] + stress[1])
        phi = float(np.pi / 4 * (eng.d ** 2).sum() / (eng.box[0] * eng.box[1]))
        if len(pts) >= 1 and p > 0:
            q0, y0 = pts[-1]
            if q0 != phi and y0 != p:
                eng.last_excess = max(abs((math.log(phi) - math.log(q0)) / (math.log(p) - math.log(y0))), 1e-6)
        if abs(p / target - 1) < 0.3 * proto.pressure_tol and fb <= proto.force_tol:
            return m, fb
        if eng.steps >= proto.max_steps:
            return m, fb
        jammed = p > 1e-3 * target
        if jammed:
            pts.append((phi, p))
        else:
            lo = phi if lo is None else max(lo, phi)
        if len(pts) >= 2:
            (p1, y1), (p2, y2) = pts[-2], pts[-1]
            slope = (y2 - y1) / (p2 - p1) if p2 != p1 else None
            new = p2 + (target - y2) / slope if slope and slope > 0 else None
        elif len(pts) == 1:
            # p ~ c (phi - phi_J) with phi_J about 0.84: the first step from one point
            c = pts[0][1] / max(pts[0][0] - 0.838, 1e-4)
            new = pts[0][0] + (target - pts[0][1]) / c
        else:
            new = None
        hi = min((q for q, y in pts), default=None)
        if new is None or (lo is not None and new <= lo) or not math.isfinite(new):
            if lo is not None and hi is not None:
                new = 0.5 * (lo + hi)
            elif hi is not None:
                new = hi - 0.002
            else:
                new = lo + 0.002
        new = min(max(new, phi - 0.02), phi + 0.02)
        s = math.sqrt(phi / new)
        eng.rescale(s, s)
    return m, fb


def make_packing(proto: PackingProtocol, seed: int) -> Packing:
    """Make and check one packing (random start from ``SeedSequence(seed)``).

    Returns
    -------
    Packing
        ``ok`` says whether every check passed (``why`` names the first that did not).
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    n = proto.n_grains
    d = np.where(np.arange(n) < n // 2, DIAMETERS[0], DIAMETERS[1])
    area = np.pi / 4 * (d ** 2).sum() / proto.phi_start
    r = proto.stress_ratio
    # start with the aspect an affine strain would need (a guess; the ramp corrects it)
    box = (math.sqrt(area), math.sqrt(area))
    x = rng.random((n, 2)) * np.array(box)
    eng = _Engine(x, d, box)
    try:
        sxx_t, syy_t = proto.targets
        m, fb = _secant_pressure(eng, proto, proto.pressure)
        best_ratio = m[5][0] / m[5][1] if m[5][1] > 0 else float("nan")
        if r != 1.0:
            m, fb, best_ratio = _aspect_ramp(eng, proto, m, fb)
        x, i, j, f, nvec, stress = m
        rat = remove_rattlers(n, i, j)
        keep = ~(rat[i] | rat[j])
        i, j, f, nvec = i[keep], j[keep], f[keep], nvec[keep]
        fb_kept = float(_net_force(n, i, j, f, nvec)[~rat].max() / f.mean()) if f.size else math.inf
        theta = np.mod(np.arctan2(nvec[:, 1], nvec[:, 0]), 2 * np.pi)
        pk = Packing(seed, x, d, eng.box, i, j, f, theta, stress, rat, fb_kept, eng.minimisations, eng.steps,
                     time.perf_counter() - t0)
    finally:
        eng.close()
    err = max(abs(pk.stress[0] / sxx_t - 1), abs(pk.stress[1] / syy_t - 1)) if r != 1.0 \
        else abs(pk.pressure / proto.pressure - 1)
    pk.checks = {"pressure_error": float(err), "force_balance": pk.force_balance, "Z": pk.Z,
                 "best_ratio": float(best_ratio)}
    if f.size == 0:
        pk.why = "no contacts left after rattler removal (unjammed)"
    elif pk.force_balance > proto.force_tol:
        pk.why = f"net force {pk.force_balance:.2e} of the mean contact force > {proto.force_tol:g}"
    elif err > proto.pressure_tol:
        pk.why = f"stress {err:.2%} off its target > {proto.pressure_tol:.0%}"
        if r != 1.0:
            pk.why += f" (largest sigma_xx/sigma_yy reached {best_ratio:.3f})"
    else:
        pk.ok = True
    return pk


def _aspect_ramp(eng: _Engine, proto: PackingProtocol, m, fb, max_steps: int = 150):
    """Reach sigma_xx / sigma_yy = R and the pressure together: a 2 x 2 Broyden iteration on
    u = (ln area, ln(L_x / L_y)) against r = (ln p / p_t, ln(sigma_xx / sigma_yy) / R), one minimisation a
    step, steps capped (0.01 in the aspect: a quasi-static pure-shear ramp).

    The start Jacobian: d ln p / d ln area from the isotropic secant's last slope, and a shear response
    of -10 (the ratio's rise per unit of aspect; Broyden corrects both).  Returns _measure's tuple, the
    force balance and the largest ratio reached (a frictionless packing yields: beyond sigma_xx / sigma_yy
    about 1.2-1.25 it flows instead of holding the ratio)."""
    target = math.log(proto.stress_ratio)
    sxx_t, syy_t = proto.targets
    J = np.array([[-1.0 / max(eng.last_excess, 1e-6), 0.0], [0.0, -10.0]])
    u_prev = r_prev = None
    best = 0.0
    for _ in range(max_steps):
        stress = m[5]
        if stress[0] <= 0 or stress[1] <= 0:  # unjammed: compress back isotropically
            eng.rescale(0.999, 0.999)
            m, fb = _relax(eng, proto, proto.pressure)
            u_prev = r_prev = None
            continue
        if abs(0.5 * (stress[0] + stress[1]) / proto.pressure - 1) < 0.05:  # at the pressure (not a transient)
            best = max(best, stress[0] / stress[1])
        if max(abs(stress[0] / sxx_t - 1), abs(stress[1] / syy_t - 1)) < 0.5 * proto.pressure_tol \
                and fb <= proto.force_tol:
            break
        if eng.steps >= proto.max_steps:
            break
        u = np.array([math.log(eng.box[0] * eng.box[1]), math.log(eng.box[0] / eng.box[1])])
        r = np.array([math.log(0.5 * (stress[0] + stress[1]) / proto.pressure),
                      math.log(stress[0] / stress[1]) - target])
        if u_prev is not None:
            du, dr = u - u_prev, r - r_prev
            if du @ du > 0:
                J = J + np.outer(dr - J @ du, du) / (du @ du)
            if J[0, 0] >= 0 or J[1, 1] >= 0:  # a plastic event broke the local response: restart it
                J = np.array([[-1.0 / max(eng.last_excess, 1e-6), 0.0], [0.0, -10.0]])
        try:
            step = -np.linalg.solve(J, r)
        except np.linalg.LinAlgError:
            step = -r / np.diag(J)
        step[0] = float(np.clip(step[0], -0.01, 0.01))
        step[1] = float(np.clip(step[1], -0.01, 0.01))
        u_prev, r_prev = u, r
        eng.rescale(math.exp(0.5 * (step[0] + step[1])), math.exp(0.5 * (step[0] - step[1])))
        m, fb = _relax(eng, proto, proto.pressure)
    return m, fb, best


def make_packings(proto: PackingProtocol, n_packings: int, seed: int, max_redraws: int | None = None,
                  progress: Callable[[int, Packing], None] | None = None,
                  on_kept: Callable[[Contacts], None] | None = None) -> Contacts:
    """``n_packings`` checked packings; a failed one is redrawn with the next seed (and counted).

    Seeds are ``seed, seed + 1, ...`` in order; packing k of the output is the k-th that passed.
    ``on_kept(contacts)`` is called with the packings so far after each one kept (``attrs["partial"]`` 1
    until the last): the command line writes the file there, so an interrupted run keeps its packings.

    Raises
    ------
    PackingError
        If more than ``max_redraws`` (default: n_packings) packings fail.
    """
    if n_packings < 1:
        raise PackingError(f"--packings must be >= 1, got {n_packings}")
    max_redraws = n_packings if max_redraws is None else max_redraws
    kept, redrawn, s = [], [], seed
    reasons = []
    while len(kept) < n_packings:
        pk = make_packing(proto, s)
        if progress is not None:
            progress(s, pk)
        if pk.ok:
            kept.append(pk)
            if on_kept is not None and len(kept) < n_packings:
                part = _to_contacts(kept, proto, seed, redrawn, reasons)
                part.attrs["partial"] = 1
                on_kept(part)
        else:
            redrawn.append(s)
            reasons.append(pk.why)
            if len(redrawn) > max_redraws:
                raise PackingError(f"{len(redrawn)} packings failed their checks (last: seed {s}: {pk.why})")
        s += 1
    return _to_contacts(kept, proto, seed, redrawn, reasons)


def _to_contacts(kept: list[Packing], proto: PackingProtocol, seed: int, redrawn: list[int], reasons) -> Contacts:
    lists = {k: [] for k in ("force", "theta", "i", "j", "packing")}
    for k, pk in enumerate(kept):
        lists["force"].append(pk.force)
        lists["theta"].append(pk.theta)
        lists["i"].append(pk.i)
        lists["j"].append(pk.j)
        lists["packing"].append(np.full(pk.force.size, k))
    sxx_t, syy_t = proto.targets
    meta = {
        "pressure": np.array([pk.pressure for pk in kept]),
        "pressure_target": np.full(len(kept), proto.pressure),
        "pressure_error": np.array([pk.checks["pressure_error"] for pk in kept]),
        "stress_xx": np.array([pk.stress[0] for pk in kept]),
        "stress_yy": np.array([pk.stress[1] for pk in kept]),
        "stress_xy": np.array([pk.stress[2] for pk in kept]),
        "Z": np.array([pk.Z for pk in kept]),
        "packing_fraction": np.array([pk.packing_fraction for pk in kept]),
        "rattler_fraction": np.array([pk.rattler.mean() for pk in kept]),
        "n_grains": np.array([pk.diameters.size for pk in kept]),
        "n_contacts": np.array([pk.force.size for pk in kept]),
        "force_balance": np.array([pk.force_balance for pk in kept]),
        "seed": np.array([pk.seed for pk in kept]),
        "box_x": np.array([pk.box[0] for pk in kept]),
        "box_y": np.array([pk.box[1] for pk in kept]),
        "n_minimisations": np.array([pk.n_minimisations for pk in kept]),
        "packing_seconds": np.array([pk.seconds for pk in kept]),
    }
    attrs = {"engine": lammps_version(),
             "protocol": ("O'Hern et al. PRE 68, 011306 (2003): 2D periodic bidisperse 50:50 disks, diameters 1 and "
                          "1.4, harmonic repulsion k (d_ij - r), uniform random start at packing fraction "
                          f"{proto.phi_start}, LAMMPS CG (quadratic line search) at fixed box with a secant search on "
                          "the packing fraction (affine rescale), FIRE fallback; rattlers (< 3 contacts) removed "
                          "recursively" + ("" if proto.stress_ratio == 1 else
                                           "; box aspect ramped (pure shear) by a secant to the stress ratio")),
             "n_grains_per_packing": proto.n_grains, "pressure_target": proto.pressure,
             "stress_ratio": proto.stress_ratio, "diameter_ratio": DIAMETERS[1] / DIAMETERS[0],
             "spring_constant": SPRING, "minimiser": "cg (quadratic line search), fire fallback",
             "seed": seed, "n_redrawn": len(redrawn), "redrawn_seeds": ",".join(map(str, redrawn)) or "none",
             "force_tolerance": proto.force_tol, "pressure_tolerance": proto.pressure_tol, "partial": 0}
    if reasons:
        attrs["protocol"] += "; redrawn because: " + "; ".join(sorted(set(r.split(" > ")[0].split(" of ")[0]
                                                                           for r in reasons)))
    cat = {k: np.concatenate(v) for k, v in lists.items()}
    return Contacts(cat["force"], cat["theta"], cat["i"], cat["j"], cat["packing"], meta=meta, attrs=attrs,
                    source="edwards-full packings")
