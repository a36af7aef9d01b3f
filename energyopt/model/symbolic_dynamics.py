"""Forward dynamics of a pinocchio model as a casadi expression.

Why this exists: the closed-loop step is compiled with casadi (C code generation), so the
multibody dynamics must be a casadi expression. pinocchio can produce one through its
``pinocchio.casadi`` bindings, but the PyPI wheel (``pin``) ships without them. This module
is therefore a small recursive Newton-Euler / composite-inertia implementation over the
*reduced* model, reading joint placements, axes and spatial inertias straight from the
pinocchio model; tests hold it to pinocchio's ``aba``/``rnea``/``crba`` to 1e-10.

Conventions follow pinocchio: spatial motion = (linear, angular) in the body frame, body
inertias expressed in the joint frame, gravity = ``model.gravity.linear``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin


def joint_axis_and_kind(joint: pin.JointModel) -> tuple[np.ndarray, str]:
    """A pinocchio joint's axis (unit vector) and kind (``revolute`` or ``prismatic``); ValueError for others."""
    kind = joint.shortname()
    unit = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}
    if kind.startswith("JointModelR") and kind[-1] in unit and len(kind) == len("JointModelRX"):
        return unit[kind[-1]], "revolute"
    if kind.startswith("JointModelP") and kind[-1] in unit and len(kind) == len("JointModelPX"):
        return unit[kind[-1]], "prismatic"
    if kind == "JointModelRevoluteUnaligned":
        return np.array(joint.extract().axis, dtype=float), "revolute"
    if kind == "JointModelPrismaticUnaligned":
        return np.array(joint.extract().axis, dtype=float), "prismatic"
    raise ValueError(f"unsupported joint type {kind}")


def _rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rodrigues rotation matrix about a fixed unit axis."""
    x, y, z = (float(c) for c in axis / np.linalg.norm(axis))
    c, s = ca.cos(angle), ca.sin(angle)
    C = 1 - c
    return ca.vertcat(
        ca.horzcat(c + x * x * C, x * y * C - z * s, x * z * C + y * s),
        ca.horzcat(y * x * C + z * s, c + y * y * C, y * z * C - x * s),
        ca.horzcat(z * x * C - y * s, z * y * C + x * s, c + z * z * C),
    )


class SymbolicDynamics:
    """Casadi expressions of M(q) (with armature), the bias b(q, v) and q'' = M^-1 (tau - b).

    ``selection`` (nv x n) and ``offset`` (nv): the model's coordinates as functions of the n driven
    ones, q_model = selection q + offset (mimic joints follow their leader). The dynamics are then
    those of the constrained system, M = S^T M_model S and b = S^T b_model (S is constant, so no
    velocity-product term appears)."""

    def __init__(self, model: pin.Model, selection: np.ndarray | None = None, offset: np.ndarray | None = None):
        self.model = model
        self.selection = None if selection is None else np.asarray(selection, dtype=float)
        self.offset = np.zeros(model.nv) if offset is None else np.asarray(offset, dtype=float)
        self.n = model.nv if selection is None else self.selection.shape[1]
        self._joints = []
        for jid in range(1, model.njoints):
            axis, kind = joint_axis_and_kind(model.joints[jid])
            placement = model.jointPlacements[jid]
            inertia = model.inertias[jid]
            self._joints.append({
                "parent": model.parents[jid] - 1, "axis": axis, "kind": kind,
                "R0": np.array(placement.rotation), "p0": np.array(placement.translation),
                "mass": float(inertia.mass), "com": np.array(inertia.lever),
                "Ic": np.array(inertia.inertia), "iv": model.joints[jid].idx_v,
            })
        self.gravity = np.array(model.gravity.linear, dtype=float)
        self.armature = np.array(model.armature, dtype=float)

    def _kinematics(self, q):
        """Child-to-parent rotations R and translations p of each joint at q."""
        Rs, ps = [], []
        for jd in self._joints:
            qi = q[jd["iv"]]
            R0 = ca.DM(jd["R0"])
            p0 = ca.DM(jd["p0"])
            if jd["kind"] == "revolute":
                Rs.append(ca.mtimes(R0, _rotation(jd["axis"], qi)))
                ps.append(p0)
            else:
                Rs.append(R0)
                ps.append(p0 + ca.mtimes(R0, ca.DM(jd["axis"]) * qi))
        return Rs, ps

    def _subspace(self, jd):
        axis = ca.DM(jd["axis"])
        zero = ca.DM.zeros(3)
        return (axis, zero) if jd["kind"] == "prismatic" else (zero, axis)

    def _rnea(self, kin, v, a, gravity: bool):
        """Joint forces for velocities v and accelerations a (no armature)."""
        Rs, ps = kin
        nb = len(self._joints)
        vel, acc, forces = [None] * nb, [None] * nb, [None] * nb
        g0 = ca.DM(-self.gravity) if gravity else ca.DM.zeros(3)
        for i, jd in enumerate(self._joints):
            R, p = Rs[i], ps[i]
            if jd["parent"] < 0:
                vp_lin, vp_ang = ca.DM.zeros(3), ca.DM.zeros(3)
                ap_lin, ap_ang = g0, ca.DM.zeros(3)
            else:
                vp_lin, vp_ang = vel[jd["parent"]]
                ap_lin, ap_ang = acc[jd["parent"]]
            Rt = R.T
            # motion transform parent -> child
            v_ang = ca.mtimes(Rt, vp_ang)
            v_lin = ca.mtimes(Rt, vp_lin + ca.cross(vp_ang, p))
            a_ang = ca.mtimes(Rt, ap_ang)
            a_lin = ca.mtimes(Rt, ap_lin + ca.cross(ap_ang, p))
            s_lin, s_ang = self._subspace(jd)
            qd, qdd = v[jd["iv"]], a[jd["iv"]]
            # a += S qdd + v x (S qd)
            a_lin = a_lin + s_lin * qdd + ca.cross(v_ang, s_lin * qd) + ca.cross(v_lin, s_ang * qd)
            a_ang = a_ang + s_ang * qdd + ca.cross(v_ang, s_ang * qd)
            v_lin = v_lin + s_lin * qd
            v_ang = v_ang + s_ang * qd
            vel[i], acc[i] = (v_lin, v_ang), (a_lin, a_ang)
            m, c, Ic = jd["mass"], ca.DM(jd["com"]), ca.DM(jd["Ic"])
            # f = I a + v x* (I v); spatial inertia about the joint origin
            h_lin = m * (v_lin - ca.cross(c, v_ang))
            h_ang = ca.mtimes(Ic, v_ang) + ca.cross(c, h_lin)
            f_lin = m * (a_lin - ca.cross(c, a_ang))
            f_ang = ca.mtimes(Ic, a_ang) + ca.cross(c, f_lin)
            f_lin = f_lin + ca.cross(v_ang, h_lin)
            f_ang = f_ang + ca.cross(v_ang, h_ang) + ca.cross(v_lin, h_lin)
            forces[i] = [f_lin, f_ang]
        tau = [None] * self.model.nv
        for i in reversed(range(nb)):
            jd = self._joints[i]
            f_lin, f_ang = forces[i]
            s_lin, s_ang = self._subspace(jd)
            tau[jd["iv"]] = ca.dot(s_lin, f_lin) + ca.dot(s_ang, f_ang)
            if jd["parent"] >= 0:
                R, p = Rs[i], ps[i]
                fl = ca.mtimes(R, f_lin)
                fa = ca.mtimes(R, f_ang) + ca.cross(p, fl)
                forces[jd["parent"]][0] = forces[jd["parent"]][0] + fl
                forces[jd["parent"]][1] = forces[jd["parent"]][1] + fa
        return ca.vertcat(*tau)

    def bias(self, q, v):
        """b(q, v) = C(q, v) v + g(q) alone (one recursive Newton-Euler pass), driven coordinates."""
        if self.selection is not None:
            S = ca.DM(self.selection)
            return ca.mtimes(S.T, self._rnea(self._kinematics(ca.mtimes(S, q) + ca.DM(self.offset)), ca.mtimes(S, v),
                                             ca.SX.zeros(self.model.nv), gravity=True))
        return self._rnea(self._kinematics(q), v, ca.SX.zeros(self.n), gravity=True)

    def terms(self, q, v, armature=None):
        """M(q) with armature and bias b(q, v) = C(q, v) v + g(q), in the driven coordinates. ``armature``: an
        expression of the first n entries of the model's armature (the reflected rotors, a parameter of the
        compiled step, so that studies of one robot with other motors or gears share one step); None: the
        model's own values as constants."""
        if self.selection is not None:
            S = ca.DM(self.selection)
            q, v = ca.mtimes(S, q) + ca.DM(self.offset), ca.mtimes(S, v)
        nv = self.model.nv
        kin = self._kinematics(q)
        zeros = ca.SX.zeros(nv)
        bias = self._rnea(kin, v, zeros, gravity=True)
        columns = []
        for k in range(nv):
            e = ca.SX.zeros(nv)
            e[k] = 1.0
            columns.append(self._rnea(kin, zeros, e, gravity=False))
        if armature is None:
            diagonal = ca.DM(self.armature)
        else:
            diagonal = ca.vertcat(armature, ca.DM.zeros(nv - armature.numel())) if nv > armature.numel() else armature
        M = ca.horzcat(*columns) + ca.diag(diagonal)
        if self.selection is not None:
            M, bias = ca.mtimes([S.T, M, S]), ca.mtimes(S.T, bias)
        return M, bias

    def acceleration(self, q, v, tau):
        """q'' = M(q)^-1 (tau - b(q, v))."""
        M, bias = self.terms(q, v)
        return ca.mtimes(self.inverse(M), tau - bias)

    def inverse(self, M):
        """M^-1 of the (symmetric positive definite) mass matrix, as an expression."""
        if self.n == 1:
            return 1.0 / M
        if self.n == 2:  # explicit inverse: shorter code than a symbolic factorisation
            det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
            return ca.vertcat(ca.horzcat(M[1, 1], -M[0, 1]), ca.horzcat(-M[1, 0], M[0, 0])) / det
        return _cholesky_inverse(M, self.n)

    def functions(self) -> tuple[ca.Function, ca.Function]:
        """Numeric casadi functions (for tests): aba(q, v, tau) and terms(q, v) -> (M, b)."""
        q, v, tau = (ca.SX.sym(s, self.n) for s in ("q", "v", "tau"))
        M, b = self.terms(q, v)
        return (ca.Function("aba", [q, v, tau], [self.acceleration(q, v, tau)]),
                ca.Function("terms", [q, v], [M, b]))


def _cholesky_inverse(M, n: int):
    """Inverse of a symmetric positive definite matrix through its Cholesky factor M = L L^T, written
    out element by element: n^3/2 operations where a general symbolic solve emits several times more."""
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        diagonal = M[j, j] - sum(L[j][k] * L[j][k] for k in range(j))
        L[j][j] = ca.sqrt(diagonal)
        for i in range(j + 1, n):
            L[i][j] = (M[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    # W = L^-1 (lower triangular), then M^-1 = W^T W
    W = [[ca.SX(0)] * n for _ in range(n)]
    for i in range(n):
        W[i][i] = 1.0 / L[i][i]
        for j in range(i):
            W[i][j] = -sum(L[i][k] * W[k][j] for k in range(j, i)) / L[i][i]
    rows = [[sum(W[k][i] * W[k][j] for k in range(max(i, j), n)) for j in range(n)] for i in range(n)]
    return ca.vertcat(*[ca.horzcat(*row) for row in rows])
