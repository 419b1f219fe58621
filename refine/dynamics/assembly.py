"""Exact derivatives of the NLP, differentiated once per part on one window and scattered.

A part is a small function r(z_w, q_w) of a window of w consecutive frames: w * N_Z variables, a
contiguous slice of x = vec(Z). Its Jacobian dr/dz_w and the upper triangle of the Hessian of
y . r (y: the window's constraint multipliers, or lam_f for a cost) are built symbolically once, on
the window, and ``map``-ed over all windows. The NLP's sparse matrices are then fixed scatters of
the windows' nonzeros: the constraint Jacobian a permutation (each row belongs to one window), the
Lagrangian's Hessian a sparse 0/1 sum (windows overlap). Symbolic work is O(1) in T, numerical
work O(T). CasADi's whole-problem differentiation cost about 28 ms per frame instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .part import Part
from .reference import N_PARAMS
from .variables import N_Z, Frame, edges


@dataclass(frozen=True, eq=False)
class _Triplets:
    """Nonzeros of one part over all its windows, in global (row, col), window-major order."""

    rows: np.ndarray
    cols: np.ndarray


class MappedPart:
    """One part on all its windows: value, Jacobian nonzeros and Hessian nonzeros as mapped
    functions, and where those nonzeros go in the NLP's matrices."""

    def __init__(self, part: Part, T: int):
        w = part.window
        self.part, self.starts = part, np.asarray(part.starts(T))
        self.n = len(self.starts)
        z, q = ca.SX.sym("z", w * N_Z), ca.SX.sym("q", w * N_PARAMS)
        E = ca.DM(edges(part.config.mu))
        frames = [Frame(z[k * N_Z:(k + 1) * N_Z], E) for k in range(w)]
        r = part.expr(frames, [q[k * N_PARAMS:(k + 1) * N_PARAMS] for k in range(w)])
        self.rows = r.numel()
        y = ca.SX.sym("y", self.rows)
        J = ca.jacobian(r, z)
        H = ca.triu(ca.hessian(ca.dot(y, r), z)[0])
        name = type(part).__name__
        self._value = ca.Function(name, [z, q], [r]).map(self.n)
        # value and Jacobian in one function: they share subexpressions, and IPOPT's jac_g and grad_f want both
        self._jac = ca.Function(f"{name}_jac", [z, q], [r, J.nz[:]]).map(self.n)
        self._hess = ca.Function(f"{name}_hess", [z, q, y], [H.nz[:]]).map(self.n) if H.nnz() else None
        base = (self.starts * N_Z)[None, :]
        jr, jc = (np.asarray(a) for a in J.sparsity().get_triplet())
        hr, hc = (np.asarray(a) for a in H.sparsity().get_triplet())
        window_rows = np.arange(self.n)[None, :] * self.rows
        self.jac_triplets = _Triplets((jr[:, None] + window_rows).ravel(order="F"),
                                      (jc[:, None] + base).ravel(order="F"))
        self.hess_triplets = _Triplets((hr[:, None] + base).ravel(order="F"), (hc[:, None] + base).ravel(order="F"))
        self._x_index = (np.arange(w * N_Z)[:, None] + base).ravel(order="F").tolist()
        self._p_index = (np.arange(w * N_PARAMS)[:, None] + self.starts[None, :] * N_PARAMS).ravel(order="F").tolist()

    def windows(self, x: ca.MX, p: ca.MX) -> tuple[ca.MX, ca.MX]:
        w = self.part.window
        return (ca.reshape(x[self._x_index], w * N_Z, self.n), ca.reshape(p[self._p_index], w * N_PARAMS, self.n))

    def bind(self, x: ca.MX, p: ca.MX) -> None:
        """Slice the NLP's x and p into this part's windows, once."""
        self._zq = self.windows(x, p)
        self.value = self._value(*self._zq)  # (rows, n_windows)
        self.value_beside_jacobian, jac = self._jac(*self._zq)  # the same value, from the Jacobian's call
        self.jacobian_nonzeros = ca.vec(jac)

    def hessian_nonzeros(self, y: ca.MX) -> ca.MX | None:
        """y: (rows, n_windows) weights of the rows."""
        return None if self._hess is None else ca.vec(self._hess(*self._zq, y))


def _ccs(n_rows: int, n_cols: int, rows: np.ndarray, cols: np.ndarray) -> tuple[ca.Sparsity, np.ndarray]:
    """The compressed-column sparsity of the unique (row, col) pairs, and each pair's nonzero index."""
    keys, where = np.unique(cols.astype(np.int64) * n_rows + rows, return_inverse=True)
    counts = np.bincount(keys // n_rows, minlength=n_cols)
    colind = np.concatenate([[0], np.cumsum(counts)])
    return ca.Sparsity(n_rows, n_cols, colind.tolist(), (keys % n_rows).tolist()), where


class Derivatives:
    """The NLP's f, g and, in ``functions``, its exact derivatives in the signatures that nlpsol's
    IPOPT options ``grad_f``, ``jac_g`` and ``hess_lag`` take:
    ``grad_f(x, p) -> (f, grad f)``, ``jac_g(x, p) -> (g, dg/dx)``,
    ``hess_lag(x, p, lam_f, lam_g) -> triu(d2 (lam_f f + lam_g . g) / dx2)``."""

    def __init__(self, constraints: list[Part], costs: list[Part], T: int):
        self.x, self.p = ca.MX.sym("x", N_Z * T), ca.MX.sym("p", N_PARAMS * T)
        x, p, nx = self.x, self.p, N_Z * T
        self.constraints = [MappedPart(c, T) for c in constraints]
        self.costs = [MappedPart(c, T) for c in costs]
        for m in self.constraints + self.costs:
            m.bind(x, p)
        sizes = [m.rows * m.n for m in self.constraints]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.n_g = int(offsets[-1])
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)

        self.g = ca.vertcat(*[ca.vec(m.value) for m in self.constraints])
        self.terms = ca.vertcat(*[ca.sum2(m.value) for m in self.costs])
        self.f = ca.sum1(self.terms)

        jr = np.concatenate([m.jac_triplets.rows + o for m, o in zip(self.constraints, offsets, strict=False)])
        jc = np.concatenate([m.jac_triplets.cols for m in self.constraints])
        jac_sp, where = _ccs(self.n_g, nx, jr, jc)
        order = np.empty(len(where), dtype=int)
        order[where] = np.arange(len(where))  # rows are unique per window: a permutation
        jac_nz = ca.vertcat(*[m.jacobian_nonzeros for m in self.constraints])
        jac = ca.MX(jac_sp, jac_nz[order.tolist()])

        grad_nz, grad_rows = [], []
        for m in self.costs:
            grad_nz.append(m.jacobian_nonzeros)
            grad_rows.append(m.jac_triplets.cols)
        grad_rows = np.concatenate(grad_rows)
        grad = ca.mtimes(_summation(nx, grad_rows), ca.vertcat(*grad_nz))

        hess_nz, hr, hc = [], [], []
        for m, o in zip(self.constraints, offsets, strict=False):
            nz = m.hessian_nonzeros(ca.reshape(lam_g[o:o + m.rows * m.n], m.rows, m.n))
            if nz is not None:
                hess_nz.append(nz)
                hr.append(m.hess_triplets.rows)
                hc.append(m.hess_triplets.cols)
        for m in self.costs:
            nz = m.hessian_nonzeros(ca.repmat(lam_f, 1, m.n))
            if nz is not None:
                hess_nz.append(nz)
                hr.append(m.hess_triplets.rows)
                hc.append(m.hess_triplets.cols)
        hess_sp, where = _ccs(nx, nx, np.concatenate(hr), np.concatenate(hc))
        hess = ca.MX(hess_sp, ca.mtimes(_summation(hess_sp.nnz(), where), ca.vertcat(*hess_nz)))

        f_beside = ca.sum1(ca.vertcat(*[ca.sum2(m.value_beside_jacobian) for m in self.costs]))
        g_beside = ca.vertcat(*[ca.vec(m.value_beside_jacobian) for m in self.constraints])
        self.functions = {"grad_f": ca.Function("grad_f", [x, p], [f_beside, grad]),
                          "jac_g": ca.Function("jac_g", [x, p], [g_beside, jac]),
                          "hess_lag": ca.Function("hess_lag", [x, p, lam_f, lam_g], [hess])}


def _summation(n_out: int, targets: np.ndarray) -> ca.DM:
    """The sparse 0/1 matrix S (n_out, len(targets)) with (S v)_i = sum of v_k over targets_k = i
    (one nonzero per column, so its compressed-column form is immediate)."""
    n = len(targets)
    return ca.DM(ca.Sparsity(n_out, n, list(range(n + 1)), targets.astype(int).tolist()), 1.0)
