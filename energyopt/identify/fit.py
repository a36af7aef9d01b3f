"""The fit of identification: base parameters by least squares (their values, standard errors and the condition
number say what the log can tell), and the physically consistent estimate by a semidefinite program.

Unknowns x: the change delta of each identified body's 10 dynamic parameters from the study's (model.py),
with friction each axis' total Coulomb and viscous friction, and two nuisances of the measurement per axis,
fitted, reported and never written into the study:

- an apparent inertia of the sampling: a drive that interpolates its setpoints per bus cycle accelerates in
  bursts inside each cycle, and the current sampled at the cycle's end is below the cycle's mean by a share of
  the acceleration (measured on the emulator: -0.029 A per rad/s^2 on the reference study's A2, about half its
  inertia): a column qdd per axis, unconstrained (the twin models the sampling itself);
- the current sensor's offset i0 [A]: its column is dy/di (model.current_gain); each pass takes the offset
  found off the measured current and fits what is left.

Rows: every sample and axis of every log whose velocity's sign is certain (model.Samples.certain: near
standstill the friction is not known), each axis' rows weighted by 1 / (its residual's rms after a first
unweighted pass), so that axes of different torque weigh alike.

- **Base parameters**: the columns of the (column-scaled) regressor that a rank-revealing QR (scipy.linalg.qr
  with pivoting) keeps, at a relative tolerance BASE_TOLERANCE; ordinary least squares on them gives the base
  values and their standard errors sigma^2 (W_b^T W_b)^-1 / (2 f_c dt) (the filter leaves 2 f_c independent
  samples a second: signals.py), and cond(W_b) is the condition number reported.
- **Separability of the friction**: where an axis' Coulomb and viscous estimates correlate beyond
  SEPARABLE_CORRELATION, or one of them is no base parameter (the log moves that axis at too few speeds to
  tell them apart), the axis keeps the study's split and one factor on both is fitted; the result says so.
  (A split that is merely noisy is kept fitted: the two together still fit the friction over the speeds the
  log has, which is what a prediction at those speeds needs; its standard errors say how noisy.)
- **Consistent estimate**: min ||W x - y||^2 + rho sum_j (delta_j / s_j)^2 subject to every identified body's
  pseudo-inertia (model.pseudo_inertia) of pi_study + delta positive semidefinite and the friction >= 0; s_j
  the parameter's scale (parameter_scales: the body's mass, mass x distance, mass x distance^2), rho =
  REGULARISATION x the number of rows: a change of a whole scale in a direction the logs do not see costs as
  much as 1e-4 of the rows one standard deviation worse, so such directions keep the study's values, while any
  direction the logs see is fitted. A quadratic objective with 4 x 4 PSD cones and a nonnegative cone:
  clarabel (PSDTriangleConeT).
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np
from scipy import sparse
from scipy.linalg import qr

from ..errors import ArgumentError, SolverError
from .model import AxisTrain, Samples, current_gain, gear_torque, joint_torque, pseudo_inertia

BASE_TOLERANCE = 1e-6
REGULARISATION = 1e-4
#: fits repeated with the gear loss of the new friction and the current offset found
PASSES = 4
#: |correlation| of an axis' Coulomb and viscous estimates beyond which the log cannot tell them apart
SEPARABLE_CORRELATION = 0.98


@dataclass(frozen=True)
class Fit:
    """What the fit found: pi (10 n_bodies) of every body (the unidentified ones as the study has them), the
    friction totals (n,) [N m, N m s/rad], the base parameters (names, values, standard errors), the condition
    number of the base regressor, the unconstrained least-squares pi (for comparison) and its consistency."""

    pi: np.ndarray
    coulomb: np.ndarray
    viscous: np.ndarray
    base_names: list[str]
    base_values: np.ndarray
    base_std: np.ndarray
    condition_number: float
    unconstrained_pi: np.ndarray
    rows: int
    #: per axis the apparent inertia of sampling the current at a frame's end [kg m^2, joint side]: a nuisance
    #: of the measurement, not of the machine (it is not written into the study; the twin models the sampling)
    sampling_inertia: np.ndarray
    #: per axis the current sensor's offset [A] and its standard error (NaN where the logs do not determine it)
    current_offset_a: np.ndarray
    current_offset_std_a: np.ndarray
    #: per axis the correlation of the Coulomb and viscous estimates (NaN without friction), and whether the
    #: axis keeps the study's split of them (the log could not separate them)
    friction_correlation: np.ndarray
    friction_split_kept: tuple[bool, ...]
    #: per axis the samples left out of the fit: the velocity's sign was uncertain
    uncertain_samples: tuple[int, ...]


PARAMETER_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


@dataclass(frozen=True)
class Layout:
    """The fit's columns: the bodies' 10 parameters each; with friction, per axis Coulomb and viscous (or, for
    the axes in ``kept``, one factor on the study's pair); each axis' sampling inertia; each axis' current
    offset where ``offsets``."""

    bodies: tuple[int, ...]
    friction: bool
    n: int
    kept: tuple[int, ...] = ()
    offsets: bool = True

    @property
    def split(self) -> list[int]:
        """The axes whose Coulomb and viscous friction are fitted apart."""
        return [k for k in range(self.n) if self.friction and k not in self.kept]

    def names(self) -> list[str]:
        """The columns' names, in order."""
        out = [f"body{b}.{p}" for b in self.bodies for p in PARAMETER_NAMES]
        out += [f"axis{k}.coulomb" for k in self.split] + [f"axis{k}.viscous" for k in self.split]
        out += [f"axis{k}.friction_factor" for k in (self.kept if self.friction else ())]
        out += [f"axis{k}.sampling_inertia" for k in range(self.n)]
        return out + ([f"axis{k}.current_offset" for k in range(self.n)] if self.offsets else [])

    def index(self, name: str) -> int | None:
        """A column's index by name (None where the layout has no such column)."""
        names = self.names()
        return names.index(name) if name in names else None


def regressor_columns(samples: list[Samples], bodies: list[int], friction: bool, n: int,
                      layout: Layout | None = None, axes: list[AxisTrain] | None = None,
                      gains: list[np.ndarray] | None = None) -> tuple[np.ndarray, list[str]]:
    """The fit's regressor (rows: every sample and axis) and its columns' names (``layout``; by default the
    bodies, the friction apart and the sampling inertias, no offsets: the designed excitation's).
    ``axes``: the study's friction pair for the axes whose split is kept; ``gains``: per samples dy/di."""
    layout = layout or Layout(tuple(bodies), friction, n, offsets=False)
    blocks = []
    for j, s in enumerate(samples):
        eye = np.eye(n)[None, :, :]
        cols = [s.regressor[:, :, 10 * b:10 * b + 10] for b in layout.bodies]
        split = layout.split
        cols += [s.sign[:, :, None] * eye[:, :, split], s.qd[:, :, None] * eye[:, :, split]]
        if layout.friction and layout.kept:
            pair = np.array([[a.coulomb_total_nm, a.viscous_total_nm_s] for a in axes])
            both = pair[:, 0] * s.sign + pair[:, 1] * s.qd
            cols.append(both[:, :, None] * eye[:, :, list(layout.kept)])
        cols.append(s.qdd[:, :, None] * eye)          # the sampling's apparent inertia (module docstring)
        if layout.offsets:
            cols.append(gains[j][:, :, None] * eye)   # the current sensor's offset
        blocks.append(np.concatenate(cols, axis=2).reshape(-1, sum(c.shape[2] for c in cols)))
    return np.vstack(blocks), layout.names()


def _targets(samples, axes, pi0, state: "_State", friction: bool) -> np.ndarray:
    """y less the study's rigid-body torque (and, without friction, the study's friction), every sample and
    axis; the gear loss on the model torque of ``state``."""
    out = []
    for s in samples:
        gear = gear_torque(s, axes, state.pi, state.coulomb, state.viscous, state.sampling)
        y = joint_torque(s, axes, state.coulomb, state.viscous, gear) - np.einsum("tkp,p->tk", s.regressor, pi0) \
            - s.armature
        if not friction:
            y = y - state.coulomb * s.sign - state.viscous * s.qd
        out.append(y.reshape(-1))
    return np.concatenate(out)


def _svec(M: np.ndarray) -> np.ndarray:
    """Upper triangle, column by column, off-diagonals times sqrt 2 (clarabel's PSD triangle)."""
    return np.array([M[i, j] * (1.0 if i == j else np.sqrt(2.0)) for j in range(M.shape[0]) for i in range(j + 1)])


def parameter_scales(p: np.ndarray) -> np.ndarray:
    """The scale of each of a body's 10 dynamic parameters (the regularisation's unit): its mass (at least
    1 kg), that times its centre of mass's distance (at least 0.1 m), that times the distance again."""
    mass = max(float(p[0]), 1.0)
    length = max(float(np.linalg.norm(p[1:4])) / max(float(p[0]), 1e-9), 0.1)
    return np.array([mass] + [mass * length] * 3 + [mass * length ** 2] * 6)


def _consistent(W: np.ndarray, y: np.ndarray, pi0: np.ndarray, bodies: list[int] | tuple[int, ...],
                nonnegative: list[int]) -> np.ndarray:
    """The SDP of the module docstring, in column-scaled variables z = x / D; ``nonnegative``: the columns
    (the friction's) whose value is >= 0."""
    norms = np.linalg.norm(W, axis=0)
    seen = norms > 1e-9 * max(float(np.max(norms)), 1e-300)
    D = np.where(seen, 1.0 / np.where(seen, norms, 1.0), 1.0 / max(float(np.max(norms)), 1e-300))   # unseen: held
    Ws = W * D
    H = Ws.T @ Ws
    m = W.shape[1]
    # towards the study: a change of one parameter scale costs REGULARISATION x rows (each row weighs one sigma)
    scales = np.concatenate([parameter_scales(pi0[10 * b:10 * b + 10]) for b in bodies] + [np.full(m - 10 * len(bodies), np.inf)])
    reg = REGULARISATION * W.shape[0] * (D / scales) ** 2
    P = sparse.csc_matrix(np.triu(2.0 * (H + np.diag(reg))))
    q = -2.0 * Ws.T @ y
    rows, b, cones = [], [], []
    for j, body in enumerate(bodies):
        J0 = pseudo_inertia(pi0[10 * body:10 * body + 10])
        block = np.zeros((10, m))
        for p in range(10):
            e = np.zeros(10)
            e[p] = 1.0
            E = pseudo_inertia(e)
            block[:, 10 * j + p] = -_svec(E) * D[10 * j + p]
        rows.append(block)
        b.append(_svec(J0))
        cones.append(clarabel.PSDTriangleConeT(4))
    if nonnegative:                                   # the friction >= 0: -x + s = 0, s >= 0
        block = np.zeros((len(nonnegative), m))
        for row, column in enumerate(nonnegative):
            block[row, column] = -D[column]
        rows.append(block)
        b.append(np.zeros(len(nonnegative)))
        cones.append(clarabel.NonnegativeConeT(len(nonnegative)))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    if not rows:                                      # nothing constrained: plain regularised least squares
        z = np.linalg.solve(H + np.diag(reg), Ws.T @ y)
        return z * D
    solver = clarabel.DefaultSolver(P, q, sparse.csc_matrix(np.vstack(rows)), np.concatenate(b), cones, settings)
    solution = solver.solve()
    if str(solution.status) not in ("Solved", "AlmostSolved"):
        raise SolverError("identify", None, "clarabel", str(solution.status),
                          "the consistent fit did not solve; check the log's excitation ({{design_excitation}})")
    return np.asarray(solution.x) * D




def _weighted(W: np.ndarray, y: np.ndarray, rows: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The rows kept (``rows``, a mask over every sample and axis), each axis' weighted by 1 / its residual's
    rms after an unweighted pass."""
    axis = np.tile(np.arange(n), W.shape[0] // n)[rows]
    W, y = W[rows], y[rows]
    first = np.linalg.lstsq(W, y, rcond=None)[0]
    resid = y - W @ first
    weight = np.array([1.0 / max(float(np.sqrt(np.mean(resid[axis == k] ** 2))) if np.any(axis == k) else 1.0,
                                 1e-9) for k in range(n)])
    w = weight[axis]
    return W * w[:, None], y * w


@dataclass
class _State:
    """The estimate a pass starts from: the bodies' parameters (10 n_bodies); friction totals, sampling
    inertias, current offsets (n,) each."""

    pi: np.ndarray
    coulomb: np.ndarray
    viscous: np.ndarray
    sampling: np.ndarray
    offset: np.ndarray


def _unpack(x: np.ndarray, layout: Layout, axes: list[AxisTrain], state: _State, pi0: np.ndarray) -> _State:
    """The next pass' estimate from the solution x (the offsets: the solution's increment on them)."""
    coulomb, viscous = state.coulomb.copy(), state.viscous.copy()
    for k in range(layout.n):
        if not layout.friction:
            continue
        if k in layout.kept:
            factor = x[layout.index(f"axis{k}.friction_factor")]
            coulomb[k], viscous[k] = factor * axes[k].coulomb_total_nm, factor * axes[k].viscous_total_nm_s
        else:
            coulomb[k], viscous[k] = x[layout.index(f"axis{k}.coulomb")], x[layout.index(f"axis{k}.viscous")]
    sampling = np.array([x[layout.index(f"axis{k}.sampling_inertia")] for k in range(layout.n)])
    offset = state.offset + (np.array([x[layout.index(f"axis{k}.current_offset")] for k in range(layout.n)])
                             if layout.offsets else 0.0)
    pi = pi0.copy()
    for j, body in enumerate(layout.bodies):
        pi[10 * body:10 * body + 10] += x[10 * j:10 * j + 10]
    return _State(pi, coulomb, viscous, sampling, offset)


def _passes(samples: list[Samples], axes: list[AxisTrain], pi0: np.ndarray, layout: Layout):
    """The consistent fit repeated PASSES times (module docstring): the estimate, the last pass' x, its
    weighted regressor and targets."""
    state = _State(pi0.copy(), np.array([a.coulomb_total_nm for a in axes]),
                   np.array([a.viscous_total_nm_s for a in axes]), np.zeros(layout.n), np.zeros(layout.n))
    rows = np.concatenate([s.certain.reshape(-1) for s in samples])
    nonnegative = [layout.index(name) for name in layout.names() if name.endswith(("coulomb", "viscous", "factor"))]
    for _ in range(PASSES):
        corrected = [s.corrected(state.offset) for s in samples]
        gains = [current_gain(s, axes) for s in corrected] if layout.offsets else None
        W, _ = regressor_columns(corrected, list(layout.bodies), layout.friction, layout.n, layout, axes, gains)
        y = _targets(corrected, axes, pi0, state, layout.friction)
        Ww, yw = _weighted(W, y, rows, layout.n)
        x = _consistent(Ww, yw, pi0, layout.bodies, nonnegative)
        state = _unpack(x, layout, axes, state, pi0)
    return state, x, Ww, yw


@dataclass(frozen=True)
class _Statistics:
    """The base parameters (their column indices, values, covariance), the condition number, and the
    covariance of every column (pseudo-inverse: NaN-free, large where unseen)."""

    base: np.ndarray
    values: np.ndarray
    covariance: np.ndarray
    condition: float
    rank: int


def _statistics(Ww: np.ndarray, yw: np.ndarray, independent: float) -> _Statistics:
    """Base parameters by a rank-revealing QR and least squares on them (module docstring); ``independent``:
    the share of the rows that are independent samples (the filter's 2 f_c dt, at most 1)."""
    scale = 1.0 / np.maximum(np.linalg.norm(Ww, axis=0), 1e-12)
    _, R, piv = qr(Ww * scale, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    rank = int(np.sum(diag > BASE_TOLERANCE * diag[0]))
    base = np.sort(piv[:rank])
    Wb = Ww[:, base]
    values, *_ = np.linalg.lstsq(Wb, yw, rcond=None)
    sigma2 = float(np.sum((yw - Wb @ values) ** 2) / max(len(yw) - rank, 1)) / independent
    covariance = sigma2 * np.linalg.pinv(Wb.T @ Wb)
    condition = float(np.linalg.cond(Wb / np.linalg.norm(Wb, axis=0)))
    return _Statistics(base, values, covariance, condition, rank)


def _separability(stats: _Statistics, layout: Layout):
    """Per axis the correlation of its Coulomb and viscous estimates (NaN where either is not a base
    parameter), and the axes whose split the log cannot tell (module docstring)."""
    correlation, unsplit = np.full(layout.n, np.nan), []
    where = {int(c): j for j, c in enumerate(stats.base)}
    C = stats.covariance
    for k in layout.split:
        columns = [layout.index(f"axis{k}.coulomb"), layout.index(f"axis{k}.viscous")]
        if any(c not in where for c in columns):
            unsplit.append(k)
            continue
        a, b = (where[c] for c in columns)
        correlation[k] = C[a, b] / np.sqrt(max(C[a, a] * C[b, b], 1e-300))
        if abs(correlation[k]) > SEPARABLE_CORRELATION:
            unsplit.append(k)
    return correlation, tuple(unsplit)


def fit(samples: list[Samples], axes: list[AxisTrain], pi0: np.ndarray, bodies: list[int], friction: bool,
        offsets: bool = True) -> Fit:
    """Identify (module docstring): ``bodies`` the bodies whose parameters change, ``friction`` whether each
    axis' friction totals are identified, ``offsets`` whether each axis' current sensor offset is."""
    n = len(axes)
    layout = Layout(tuple(bodies), friction, n, (), offsets)
    if not bodies and not friction:
        raise ArgumentError("what", "identifies nothing; allowed: friction, payload, inertia")
    independent = min([1.0] + [2.0 * s.signals.cutoff_hz * float(np.median(np.diff(s.time_s)))
                               for s in samples if s.signals is not None])
    state, x, Ww, yw = _passes(samples, axes, pi0, layout)
    stats = _statistics(Ww, yw, independent)
    if friction and stats.rank < 3 * n:
        raise ArgumentError("logs", f"the logs determine only {stats.rank} parameters; too short to identify: each "
                            "axis must move both ways at several speeds (record longer, or {{design_excitation}})")
    correlation, kept = _separability(stats, layout)
    if kept:                                          # the log cannot separate them: the study's split, one factor
        layout = Layout(tuple(bodies), friction, n, kept, offsets)
        state, x, Ww, yw = _passes(samples, axes, pi0, layout)
        stats = _statistics(Ww, yw, independent)
    return _result(samples, layout, state, x, Ww, yw, stats, pi0, correlation)


def _result(samples, layout: Layout, state: _State, x, Ww, yw, stats: _Statistics, pi0, correlation) -> Fit:
    """The Fit of the last pass: the bodies' parameters, the base parameters and the nuisances' errors."""
    names = layout.names()
    unconstrained = np.linalg.lstsq(Ww, yw, rcond=None)[0]
    pi, pi_free = state.pi, pi0.copy()
    for j, body in enumerate(layout.bodies):
        pi_free[10 * body:10 * body + 10] += unconstrained[10 * j:10 * j + 10]
    std = np.sqrt(np.maximum(np.diag(stats.covariance), 0.0))
    where = {int(c): j for j, c in enumerate(stats.base)}
    offset_std = np.array([std[where[i]] if (i := layout.index(f"axis{k}.current_offset")) in where else np.nan
                           for k in range(layout.n)])
    uncertain = tuple(int(sum(np.sum(~s.certain[:, k]) for s in samples)) for k in range(layout.n))
    return Fit(pi, state.coulomb, state.viscous, [names[k] for k in stats.base], stats.values, std,
               stats.condition, pi_free, len(yw), state.sampling, state.offset, offset_std, correlation,
               tuple(k in layout.kept for k in range(layout.n)), uncertain)
