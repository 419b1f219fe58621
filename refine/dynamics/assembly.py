"""Exact derivatives of the NLP, differentiated once per part on one window and scattered.

A part is a small function r(z_w, q_w) of a window of w consecutive frames: w * N_Z variables, a
contiguous slice of x = vec(Z). Its Jacobian dr/dz_w and the upper triangle of the Hessian of
y . r (y: the window's constraint multipliers, or lam_f for a cost) are built symbolically once, on
the window, and ``map``-ed over all windows. The NLP's sparse matrices are then fixed scatters of
the windows' nonzeros: the constraint Jacobian a permutation (each row belongs to one window), the
Lagrangian's Hessian a sparse 0/1 sum (windows overlap) plus lam_f times the quadratic costs'
constant Hessian, summed once. Symbolic work is O(1) in T, numerical work O(T). CasADi's
whole-problem differentiation cost about 28 ms per frame instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .part import Part
from .reference import N_PARAMS
from .variables import N_Z, Frame, edges

CSE = {"cse": True}  # common subexpressions eliminated: the Lagrangian Hessian evaluates in about half the time


@dataclass(frozen=True, eq=False)
class _Triplets:
    """Nonzeros of one part over all its windows, in global (row, col), window-major order."""

    rows: np.ndarray
    cols: np.ndarray


class MappedPart:
    """One part on all its windows: value, Jacobian nonzeros and Hessian nonzeros as mapped
    functions, and where those nonzeros go in the NLP's matrices."""

    def __init__(self, part: Part, T: int, fold_hessian: bool = False):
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
        self._value = ca.Function(name, [z, q], [r], CSE).map(self.n)
        # value and Jacobian in one function: they share subexpressions, and IPOPT's jac_g and grad_f want both
        self._jac = ca.Function(f"{name}_jac", [z, q], [r, J.nz[:]], CSE).map(self.n)
        # a cost's Hessian is lam_f H_1; where H_1 depends on neither z nor q (a quadratic cost) its nonzeros are
        # numbers, summed once over the windows instead of evaluated on each of them at every iteration. (The
        # constraints' Hessians are linear in their multipliers with constant coefficients too, but as one constant
        # sparse matrix those coefficients cost more to build than their mapped evaluation costs in a solve.)
        self.hessian_coefficients = None
        if fold_hessian and H.nnz() and self.rows == 1 and not ca.depends_on(H, ca.vertcat(z, q)):
            A = ca.Function(f"{name}_hess_coefficients", [y], [H.nz[:]])
            self.hessian_coefficients = np.asarray(A(1)).reshape(H.nnz(), 1)
        mapped = H.nnz() and self.hessian_coefficients is None
        self._hess = ca.Function(f"{name}_hess", [z, q, y], [H.nz[:]], CSE).map(self.n) if mapped else None
        base = (self.starts * N_Z)[None, :]
        jr, jc = (np.asarray(a) for a in J.sparsity().get_triplet())
        hr, hc = (np.asarray(a) for a in H.sparsity().get_triplet())
        window_rows = np.arange(self.n)[None, :] * self.rows
        self.jac_triplets = _Triplets((jr[:, None] + window_rows).ravel(order="F"),
                                      (jc[:, None] + base).ravel(order="F"))
        self.hess_triplets = _Triplets((hr[:, None] + base).ravel(order="F"), (hc[:, None] + base).ravel(order="F"))

    def windows(self, x: ca.MX, p: ca.MX) -> tuple[ca.MX, ca.MX]:
        """x and p sliced into this part's windows, (w N_Z, n) and (w N_PARAMS, n): one frame's window is
        the frames themselves, no copy."""
        w, T = self.part.window, x.numel() // N_Z
        if w == 1 and self.n == T:
            return ca.reshape(x, N_Z, T), ca.reshape(p, N_PARAMS, T)
        xi = (np.arange(w * N_Z)[:, None] + self.starts[None, :] * N_Z).ravel(order="F").tolist()
        pi = (np.arange(w * N_PARAMS)[:, None] + self.starts[None, :] * N_PARAMS).ravel(order="F").tolist()
        return ca.reshape(x[xi], w * N_Z, self.n), ca.reshape(p[pi], w * N_PARAMS, self.n)

    def bind(self, zq: tuple[ca.MX, ca.MX]) -> None:
        """Evaluate on the NLP's windows ``zq`` (from :meth:`windows`, shared by parts with the same windows)."""
        self._zq = zq
        self.value = self._value(*self._zq)  # (rows, n_windows)
        self.value_beside_jacobian, jac = self._jac(*self._zq)  # the same value, from the Jacobian's call
        self.jacobian_nonzeros = ca.vec(jac)

    @property
    def has_hessian(self) -> bool:
        """Whether the Hessian is evaluated on the windows (not zero, not folded into a constant)."""
        return self._hess is not None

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

    def __init__(self, constraints: list[Part], costs: list[Part], T: int, rows: list[np.ndarray] | None = None):
        """``rows``: per constraint, which of its rows (rows x windows, column-major) enter g; default all."""
        self.x, self.p = ca.MX.sym("x", N_Z * T), ca.MX.sym("p", N_PARAMS * T)
        x, p, nx = self.x, self.p, N_Z * T
        self.constraints = [MappedPart(c, T) for c in constraints]
        self.costs = [MappedPart(c, T, fold_hessian=True) for c in costs]
        shared: dict[tuple[int, ...], tuple[ca.MX, ca.MX]] = {}  # parts with the same windows slice x once
        for m in self.constraints + self.costs:
            key = (m.part.window, *m.starts.tolist())
            m.bind(shared[key] if key in shared else shared.setdefault(key, m.windows(x, p)))
        rows = rows or [np.ones(m.rows * m.n, bool) for m in self.constraints]
        kept = [np.flatnonzero(k) for k in rows]
        offsets = np.concatenate([[0], np.cumsum([len(k) for k in kept])]).astype(int)
        self.n_g = int(offsets[-1])
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)

        def pick(v: ca.MX, k: np.ndarray) -> ca.MX:
            return v if len(k) == v.numel() else v[k.tolist()]

        self.g = ca.vertcat(*[pick(ca.vec(m.value), k) for m, k in zip(self.constraints, kept, strict=True)])
        self.terms = ca.vertcat(*[ca.sum2(m.value) for m in self.costs])
        self.f = ca.sum1(self.terms)

        # each Jacobian row belongs to one window: keep the nonzeros of kept rows, renumbered
        jr, jc, jac_nz = [], [], []
        for m, k, o in zip(self.constraints, rows, offsets, strict=False):
            sel = k[m.jac_triplets.rows]
            jr.append((np.cumsum(k) - 1)[m.jac_triplets.rows[sel]] + o)
            jc.append(m.jac_triplets.cols[sel])
            jac_nz.append(pick(m.jacobian_nonzeros, np.flatnonzero(sel)))
        jac_sp, where = _ccs(self.n_g, nx, np.concatenate(jr), np.concatenate(jc))
        order = np.empty(len(where), dtype=int)
        order[where] = np.arange(len(where))  # a permutation
        jac = ca.MX(jac_sp, ca.vertcat(*jac_nz)[order.tolist()])

        grad_nz, grad_rows = [], []
        for m in self.costs:
            grad_nz.append(m.jacobian_nonzeros)
            grad_rows.append(m.jac_triplets.cols)
        grad_rows = np.concatenate(grad_rows)
        grad = ca.mtimes(_summation(nx, grad_rows), ca.vertcat(*grad_nz))

        # Lagrangian Hessian: the mapped parts' nonzeros, and lam_f times the quadratic costs' constant ones
        hess_nz, hr, hc = [], [], []
        for m, k, o in zip(self.constraints, kept, offsets, strict=False):
            if m.has_hessian:
                y = lam_g[o:o + len(k)]  # a part's kept rows are contiguous in g
                if len(k) < m.rows * m.n:  # left-out rows weigh 0
                    y = ca.mtimes(_summation(m.rows * m.n, k), y)
                hess_nz.append(m.hessian_nonzeros(ca.reshape(y, m.rows, m.n)))
                hr.append(m.hess_triplets.rows)
                hc.append(m.hess_triplets.cols)
        folded = [m for m in self.costs if m.hessian_coefficients is not None]
        for m in self.costs:
            if m.has_hessian:
                hess_nz.append(m.hessian_nonzeros(ca.repmat(lam_f, 1, m.n)))
                hr.append(m.hess_triplets.rows)
                hc.append(m.hess_triplets.cols)
        n_mapped = sum(len(r) for r in hr)
        hess_sp, where = _ccs(nx, nx, np.concatenate(hr + [m.hess_triplets.rows for m in folded]),
                              np.concatenate(hc + [m.hess_triplets.cols for m in folded]))
        hess = ca.mtimes(_summation(hess_sp.nnz(), where[:n_mapped]), ca.vertcat(*hess_nz))
        if folded:
            unit = np.concatenate([np.tile(m.hessian_coefficients[:, 0], m.n) for m in folded])
            hess += lam_f * ca.DM(np.bincount(where[n_mapped:], unit, hess_sp.nnz()))
        hess = ca.MX(hess_sp, hess)

        f_beside = ca.sum1(ca.vertcat(*[ca.sum2(m.value_beside_jacobian) for m in self.costs]))
        g_beside = ca.vertcat(*[pick(ca.vec(m.value_beside_jacobian), k)
                                for m, k in zip(self.constraints, kept, strict=True)])
        self.functions = {"grad_f": ca.Function("grad_f", [x, p], [f_beside, grad]),
                          "jac_g": ca.Function("jac_g", [x, p], [g_beside, jac]),
                          "hess_lag": ca.Function("hess_lag", [x, p, lam_f, lam_g], [hess])}


def _summation(n_out: int, targets: np.ndarray) -> ca.DM:
    """The sparse 0/1 matrix S (n_out, len(targets)) with (S v)_i = sum of v_k over targets_k = i
    (one nonzero per column, so its compressed-column form is immediate)."""
    n = len(targets)
    return ca.DM(ca.Sparsity(n_out, n, list(range(n + 1)), targets.astype(int).tolist()), 1.0)
