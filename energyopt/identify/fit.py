"""The fit of identification: base parameters by least squares (their values, standard errors and the condition
number say what the log can tell), and the physically consistent estimate by a semidefinite program.

Unknowns x: the change delta of each identified body's 10 dynamic parameters from the study's (model.py),
with friction each axis' total Coulomb and viscous friction, and per axis an apparent inertia of the
measurement: a drive that interpolates its setpoints per bus cycle accelerates in bursts inside each cycle, and
the current sampled at the cycle's end is below the cycle's mean by a share of the acceleration (measured on the
emulator: -0.029 A per rad/s^2 on the reference study's A2, about half its inertia). It is fitted as a nuisance
(a column qdd per axis, unconstrained), reported, and not written into the study (the twin models the sampling). Rows: every sample and axis of every log, each
axis' rows weighted by 1 / (its residual's rms after a first unweighted pass), so that axes of different torque
weigh alike.

- **Base parameters**: the columns of the (column-scaled) regressor that a rank-revealing QR (scipy.linalg.qr
  with pivoting) keeps, at a relative tolerance BASE_TOLERANCE; ordinary least squares on them gives the base
  values and their standard errors sigma^2 (W_b^T W_b)^-1, and cond(W_b) is the condition number reported.
- **Consistent estimate**: min ||W x - y||^2 + rho sum_j (delta_j / s_j)^2 subject to every identified body's
  pseudo-inertia (model.pseudo_inertia) of pi_study + delta positive semidefinite and F_c, F_v >= 0; s_j the
  parameter's scale (parameter_scales: the body's mass, mass x distance, mass x distance^2), rho =
  REGULARISATION x the number of rows: a change of a whole scale in a direction the logs do not see costs as
  much as 1e-4 of the rows one standard deviation worse, so such directions keep the study's values, while any
  direction the logs see is fitted. A quadratic objective with 4 x 4 PSD cones and
  a nonnegative cone: clarabel (PSDTriangleConeT).
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np
from scipy import sparse
from scipy.linalg import qr

from ..errors import ArgumentError, SolverError
from .model import AxisTrain, Samples, joint_torque, pseudo_inertia

BASE_TOLERANCE = 1e-6
REGULARISATION = 1e-4
#: fits repeated with the gear loss of the new friction
PASSES = 3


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


PARAMETER_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


def regressor_columns(samples: list[Samples], bodies: list[int], friction: bool, n: int) -> tuple[np.ndarray, list[str]]:
    """The fit's regressor (rows: every sample and axis) and the names of its columns: the bodies' 10 dynamic
    parameters each, with friction each axis' Coulomb and viscous totals, each axis' sampling inertia."""
    blocks, names = [], []
    for s in samples:
        cols = [s.regressor[:, :, 10 * b:10 * b + 10] for b in bodies]
        eye = np.eye(n)[None, :, :]
        if friction:
            cols += [s.sign[:, :, None] * eye, s.qd[:, :, None] * eye]
        cols.append(s.qdd[:, :, None] * eye)          # the sampling's apparent inertia (module docstring)
        blocks.append(np.concatenate(cols, axis=2).reshape(-1, sum(c.shape[2] for c in cols)))
    names = [f"body{b}.{p}" for b in bodies for p in PARAMETER_NAMES]
    if friction:
        names += [f"axis{k}.coulomb" for k in range(n)] + [f"axis{k}.viscous" for k in range(n)]
    names += [f"axis{k}.sampling_inertia" for k in range(n)]
    return np.vstack(blocks), names


def _targets(samples, axes, pi0, coulomb, viscous, friction: bool) -> np.ndarray:
    out = []
    for s in samples:
        y = joint_torque(s, axes, coulomb, viscous) - np.einsum("tkp,p->tk", s.regressor, pi0) - s.armature
        if not friction:
            y = y - coulomb * s.sign - viscous * s.qd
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


def _consistent(W: np.ndarray, y: np.ndarray, pi0: np.ndarray, bodies: list[int], friction: bool, n: int) -> np.ndarray:
    """The SDP of the module docstring, in column-scaled variables z = x / D."""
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
    if friction:                                      # F_c, F_v >= 0: -x + s = 0, s >= 0 (not the sampling's)
        k0 = 10 * len(bodies)
        block = np.zeros((2 * n, m))
        for k in range(2 * n):
            block[k, k0 + k] = -D[k0 + k]
        rows.append(block)
        b.append(np.zeros(2 * n))
        cones.append(clarabel.NonnegativeConeT(2 * n))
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


def fit(samples: list[Samples], axes: list[AxisTrain], pi0: np.ndarray, bodies: list[int], friction: bool) -> Fit:
    """Identify (module docstring): ``bodies`` the bodies whose parameters change, ``friction`` whether each
    axis' friction totals are identified."""
    n = len(axes)
    coulomb = np.array([a.coulomb_total_nm for a in axes])
    viscous = np.array([a.viscous_total_nm_s for a in axes])
    W, names = regressor_columns(samples, bodies, friction, n)
    if W.shape[1] == 0:
        raise ArgumentError("what", "identifies nothing; allowed: friction, payload, inertia")
    for _ in range(PASSES):
        y = _targets(samples, axes, pi0, coulomb, viscous, friction)
        # a first unweighted pass for the axes' weights, then the weighted fit
        first = np.linalg.lstsq(W, y, rcond=None)[0]
        resid = (y - W @ first).reshape(-1, n)
        weight = 1.0 / np.maximum(np.sqrt(np.mean(resid ** 2, axis=0)), 1e-9)
        rows_w = np.tile(weight, W.shape[0] // n)
        Ww, yw = W * rows_w[:, None], y * rows_w
        x = _consistent(Ww, yw, pi0, bodies, friction, n)
        if friction:
            coulomb, viscous = x[10 * len(bodies):10 * len(bodies) + n], x[10 * len(bodies) + n:10 * len(bodies) + 2 * n]
        sampling = x[-n:]
    # base parameters: what the (weighted) regressor can tell
    scale = 1.0 / np.maximum(np.linalg.norm(Ww, axis=0), 1e-12)
    _, R, piv = qr(Ww * scale, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    rank = int(np.sum(diag > BASE_TOLERANCE * diag[0]))
    if friction and rank < 3 * n:
        raise ArgumentError("logs", f"the logs determine only {rank} parameters; too short to identify: each axis "
                         "must move both ways at several speeds (record longer, or {{design_excitation}})")
    base = np.sort(piv[:rank])
    Wb = Ww[:, base]
    values, *_ = np.linalg.lstsq(Wb, yw, rcond=None)
    dof = max(len(yw) - rank, 1)
    sigma2 = float(np.sum((yw - Wb @ values) ** 2) / dof)
    cov = sigma2 * np.linalg.pinv(Wb.T @ Wb)
    Wb_scaled = Wb / np.linalg.norm(Wb, axis=0)
    condition = float(np.linalg.cond(Wb_scaled))
    unconstrained = np.linalg.lstsq(Ww, yw, rcond=None)[0]
    pi = pi0.copy()
    pi_free = pi0.copy()
    for j, body in enumerate(bodies):
        pi[10 * body:10 * body + 10] += x[10 * j:10 * j + 10]
        pi_free[10 * body:10 * body + 10] += unconstrained[10 * j:10 * j + 10]
    return Fit(pi, coulomb, viscous, [names[k] for k in base], values, np.sqrt(np.diag(cov)), condition, pi_free,
               len(yw), sampling)
