"""Adjoint gradients against central finite differences.

Every objective/measure and both constraints (relative error <= 1e-6), for the single
integrator and the unicycle (bearings relative to its heading) and every observation model,
with distance-dependent noise and beacon covariances.
"""

import itertools

import numpy as np
import pytest

from og_planner.core.planning.gramian import MEASURES
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.objectives import PlanFunctions

SEED = 2024
H = 1e-6


def _problem(motion, kind, coeff=0.0, weight=0.0, beacon=0.0):
    d = load_scenario("paper_range_squared").to_dict()
    d.update(observation_model=kind, distance_coeff=coeff, initial_controls=None)
    if kind == "range_bearing":
        d["bearing_noise"] = 0.02
    if beacon:
        d["landmark_covariances"] = [(beacon * np.eye(2)).tolist()] * len(d["landmarks"])
    d["control_weight"] = (weight * np.array([[1.0, 0.2], [0.2, 0.5]])).tolist()
    if motion == "unicycle":
        d.update(
            motion_model="unicycle",
            motion_params={"dt": 0.8},
            start_mean=[-1.5, -0.5, 0.4],
            initial_covariance=np.diag([0.025, 0.025, 0.01]).tolist(),
            process_noise=[[0.3, 0.01, 0.0], [0.01, 0.1, 0.0], [0.0, 0.0, 0.05]],
        )
    return PlanningProblem.from_dict(d).validate()


def _fd(fun, z):
    out = []
    for i in range(z.size):
        e = np.zeros_like(z)
        e[i] = H
        out.append((fun(z + e) - fun(z - e)) / (2 * H))
    return np.array(out)


CASES = [
    (motion, kind, obj, meas)
    for motion, kind in itertools.product(["single_integrator", "unicycle"],
                                          ["range", "range_squared", "bearing",
                                           "range_bearing"])
    for obj, meas in [("tlqg", None)] + [(o, m) for o in ("og", "sfim") for m in MEASURES]
]


@pytest.mark.parametrize("motion,kind,objective,measure", CASES)
def test_objective_gradient_matches_fd(motion, kind, objective, measure):
    rng = np.random.default_rng(SEED)
    for coeff, weight, beacon in [(0.0, 0.0, 0.0), (0.05, 0.3, 0.0), (0.0, 0.0, 0.01),
                                  (0.05, 0.3, 0.01)]:
        p = _problem(motion, kind, coeff, weight, beacon)
        f = PlanFunctions(p, objective, measure)
        z = (p.initial_guess() + 0.1 * rng.normal(size=(p.horizon, 2))).ravel()
        g = f.grad(z).copy()
        fd = _fd(f.fun, z)
        if (objective != "tlqg" and measure == "neg_trace" and kind == "range"
                and motion == "single_integrator" and (coeff == 0.0 or objective == "og")
                and weight == 0.0):
            # paper eq. (trace OG rs): tr Q = (K+1) L is constant -> zero gradient (an
            # isotropic beacon covariance s I adds the constant s to every range row's R)
            assert np.abs(g).max() < 1e-10 and np.abs(fd).max() < 1e-6
            continue
        err = np.linalg.norm(g - fd) / np.linalg.norm(fd)
        assert err <= 1e-6, (coeff, weight, beacon, err)


@pytest.mark.parametrize("motion", ["single_integrator", "unicycle"])
def test_constraint_jacobian_matches_fd(motion):
    rng = np.random.default_rng(SEED)
    p = _problem(motion, "range")
    f = PlanFunctions(p, "tlqg")
    z = (p.initial_guess() + 0.1 * rng.normal(size=(p.horizon, 2))).ravel()
    J = f.constraints_jac(z)
    fd = np.array([_fd(lambda y: f.constraints(y)[i], z) for i in range(p.horizon + 1)])
    err = np.linalg.norm(J - fd) / np.linalg.norm(fd)
    assert err <= 1e-6
    c = f.constraints(z)
    U = z.reshape(-1, 2)
    np.testing.assert_allclose(c[:-1], 0.8**2 - np.sum(U**2, axis=1), atol=1e-14)


@pytest.mark.parametrize("kind", ["range", "range_squared", "bearing", "range_bearing"])
@pytest.mark.parametrize("coeff,weight", [(0.0, 0.0), (0.05, 0.3)])
@pytest.mark.parametrize("beacon", [0.0, 0.01])
def test_tlqg_hessian_matches_fd_of_gradient(kind, coeff, weight, beacon):
    """Exact second-order-adjoint Hessian (used by the interior-point solver).

    With beacon covariances ``d^2 R / dp^2`` has Hessian and third-derivative terms.
    """
    rng = np.random.default_rng(SEED)
    p = _problem("single_integrator", kind, coeff, weight, beacon)
    f = PlanFunctions(p, "tlqg")
    assert f.has_hessian
    z = (p.initial_guess() + 0.1 * rng.normal(size=(p.horizon, 2))).ravel()
    Hm = f.hess(z).copy()
    fd = np.array([(f.grad(z + H * e) - f.grad(z - H * e)) / (2 * H) for e in np.eye(z.size)])
    assert np.abs(Hm - Hm.T).max() == 0.0
    assert np.linalg.norm(Hm - fd) / np.linalg.norm(fd) <= 1e-6


def test_third_derivative_contraction_matches_fd():
    from og_planner.core.models.observation_model import make_observation_model

    rng = np.random.default_rng(SEED)
    for kind in ("range", "range_squared", "bearing"):
        obs = make_observation_model(kind, rng.normal(size=(2, 2)), 0.1)
        X = rng.normal(size=(3, 2)) * 2
        v = rng.normal(size=(3, 2, 2))
        T3 = obs.third_derivatives(X)
        fd = np.zeros_like(T3)
        for c in range(2):
            e = np.zeros(2)
            e[c] = H
            fd[..., c] = (obs.derivatives(X + e)[1] - obs.derivatives(X - e)[1]) / (2 * H)
        assert np.abs(T3 - fd).max() <= 1e-6 * max(1.0, np.abs(fd).max())
        np.testing.assert_allclose(obs.third_contracted(X, v), np.einsum("tla,tlajk->tljk", v, T3),
                                   atol=1e-12)


def test_hessian_cache_consistency():
    """hess(z) after evaluations elsewhere must not reuse stale adjoints."""
    p = _problem("single_integrator", "range")
    f = PlanFunctions(p, "tlqg")
    z = p.initial_guess().ravel()
    H_ref = f.hess(z).copy()
    f.grad(z)
    f.fun(z + 0.05)  # forward pass at another point
    np.testing.assert_array_equal(f.hess(z), H_ref)
    g_ref = PlanFunctions(p, "tlqg").grad(z + 0.05)
    np.testing.assert_allclose(f.grad(z + 0.05), g_ref, rtol=1e-14)
