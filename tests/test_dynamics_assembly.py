"""The window-wise derivatives of the dynamics NLP equal CasADi's whole-problem differentiation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from test_dynamics import _reference

from refine.dynamics import DynamicsConfig
from refine.dynamics.assembly import Derivatives
from refine.dynamics.constraints import CONSTRAINTS
from refine.dynamics.costs import COSTS
from refine.dynamics.problem import bounded_rows


@pytest.mark.parametrize("for_schedule", [False, True], ids=["every row", "the schedule's bounded rows"])
def test_assembled_jacobian_gradient_and_hessian_match_casadi_on_the_whole_problem(for_schedule):
    T = 14
    rng = np.random.default_rng(3)
    path = np.stack([np.linspace(0, 0.3, T), np.zeros(T), 0.02 * np.sin(np.arange(T))], axis=1)
    contacts = np.ones((T, 4), bool)
    contacts[5:9, :2] = False  # a left swing: schedule-dependent weights and bounds
    ref = _reference(path, contacts)
    config = DynamicsConfig()
    constraints = [c(ref, config) for c in CONSTRAINTS]
    rows = None
    if for_schedule:  # as Problem(ref, config, schedule=contacts) builds it
        rows = bounded_rows(constraints, contacts)
        assert sum(r.sum() for r in rows) < sum(r.size for r in rows)
    d = Derivatives(constraints, [c(ref, config) for c in COSTS], T, rows)

    x = rng.normal(size=d.x.numel())  # a generic point: nonlinear rows have non-zero curvature
    q = ref.params(contacts, config).ravel(order="F")
    lam_f, lam_g = 0.7, rng.normal(size=d.n_g)

    f, grad = d.functions["grad_f"](x, q)
    g, jac = d.functions["jac_g"](x, q)
    hess = d.functions["hess_lag"](x, q, lam_f, lam_g)

    # Reference derivatives: CasADi differentiates the assembled f and g as a whole.
    lg = ca.MX.sym("lg", d.n_g)
    lag = lam_f * d.f + ca.dot(lg, d.g)
    whole = ca.Function("whole", [d.x, d.p, lg], [d.f, ca.gradient(d.f, d.x), d.g, ca.jacobian(d.g, d.x),
                                                  ca.triu(ca.hessian(lag, d.x)[0])])
    f0, grad0, g0, jac0, hess0 = whole(x, q, lam_g)
    assert hess.sparsity().is_triu() and jac.shape == (d.n_g, d.x.numel())
    np.testing.assert_allclose(float(f), float(f0), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(grad).ravel(), np.asarray(grad0).ravel(), rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(np.asarray(g).ravel(), np.asarray(g0).ravel(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ca.DM(jac).full(), ca.DM(jac0).full(), rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(ca.DM(hess).full(), ca.DM(hess0).full(), rtol=1e-10, atol=1e-8)
