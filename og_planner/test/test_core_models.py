"""Motion/observation models (paper Sections II-III).

Analytic Jacobians and Hessians vs finite differences, r = 0 behaviour, registry names.
"""

import numpy as np
import pytest

from og_planner.core.models.errors import ObservationSingularityError, ProblemError
from og_planner.core.models.motion_model import SingleIntegrator, Unicycle, make_motion_model
from og_planner.core.models.observation_model import make_observation_model

RNG_SEED = 1234


def _fd_jac(fun, x, h=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("model", [SingleIntegrator(), Unicycle(dt=0.7)])
def test_motion_jacobians_match_fd(model):
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(5):
        x = rng.normal(size=model.n_x)
        u = rng.normal(size=model.n_u)
        np.testing.assert_allclose(model.A(x, u), _fd_jac(lambda y: model.f(y, u), x), atol=1e-8)
        np.testing.assert_allclose(model.B(x, u), _fd_jac(lambda v: model.f(x, v), u), atol=1e-8)
        w0 = np.zeros(model.n_w)
        np.testing.assert_allclose(model.G(x, u), _fd_jac(lambda w: model.f(x, u, w), w0),
                                   atol=1e-8)


@pytest.mark.parametrize("model", [SingleIntegrator(), Unicycle(dt=0.7)])
def test_batched_rollout_and_jacobians(model):
    rng = np.random.default_rng(RNG_SEED)
    U = rng.normal(size=(6, model.n_u))
    x0 = rng.normal(size=model.n_x)
    X = model.rollout(x0, U)
    Xref = [x0]
    for u in U:
        Xref.append(model.f(Xref[-1], u))
    np.testing.assert_allclose(X, np.array(Xref), atol=1e-12)
    A, B, G = model.jacobians(X, U)
    for t in range(6):
        np.testing.assert_allclose(A[t], model.A(X[t], U[t]), atol=1e-14)
        np.testing.assert_allclose(B[t], model.B(X[t], U[t]), atol=1e-14)
        np.testing.assert_allclose(G[t], model.G(X[t], U[t]), atol=1e-14)


def test_unicycle_jacobian_vjp_matches_fd():
    model = Unicycle(dt=0.5)
    rng = np.random.default_rng(RNG_SEED)
    U = rng.normal(size=(4, 2))
    X = model.rollout(rng.normal(size=3), U)
    Abar = rng.normal(size=(4, 3, 3))
    xbar, ubar = model.jacobian_vjp(X, U, Abar, None)
    for t in range(4):
        gx = _fd_jac(lambda y: np.sum(Abar[t] * model.A(y, U[t])), X[t])
        gu = _fd_jac(lambda v: np.sum(Abar[t] * model.A(X[t], v)), U[t])
        np.testing.assert_allclose(xbar[t], gx, atol=1e-8)
        np.testing.assert_allclose(ubar[t], gu, atol=1e-8)


def test_unicycle_jacobian_vjp_of_B_matches_fd():
    model = Unicycle(dt=0.5)
    rng = np.random.default_rng(RNG_SEED)
    U = rng.normal(size=(4, 2))
    X = model.rollout(rng.normal(size=3), U)
    Abar, Bbar = rng.normal(size=(4, 3, 3)), rng.normal(size=(4, 3, 2))
    xbar, ubar = model.jacobian_vjp(X, U, Abar, None, Bbar)
    xa, ua = model.jacobian_vjp(X, U, Abar, None)
    xb, ub = model.jacobian_vjp(X, U, None, None, Bbar)
    np.testing.assert_allclose(xbar, xa + xb, atol=1e-15)
    np.testing.assert_allclose(ubar, ua + ub, atol=1e-15)
    for t in range(4):
        gx = _fd_jac(lambda y: np.sum(Bbar[t] * model.B(y, U[t])), X[t])
        gu = _fd_jac(lambda v: np.sum(Bbar[t] * model.B(X[t], v)), U[t])
        np.testing.assert_allclose(xb[t], gx, atol=1e-8)
        np.testing.assert_allclose(ub[t], gu, atol=1e-8)


def test_a_model_without_jacobian_vjp_refuses_instead_of_zero_gradients():
    """A new model with state-dependent A that forgets jacobian_vjp must not get zeros."""
    from og_planner.core.models.motion_model import _BatchedModel

    class Forgetful(Unicycle):
        jacobian_vjp = _BatchedModel.jacobian_vjp  # as if Unicycle had not written its own

    model = Forgetful(dt=0.5)
    U = np.full((3, 2), 0.3)
    X = model.rollout(np.zeros(3), U)
    with pytest.raises(NotImplementedError, match="Forgetful.jacobian_vjp"):
        model.jacobian_vjp(X, U, np.ones((3, 3, 3)), None)
    si = SingleIntegrator(2)  # constant Jacobians: zeros are right
    xbar, ubar = si.jacobian_vjp(X[:, :2], U, np.ones((3, 2, 2)), None)
    assert xbar.shape == (3, 2) and ubar.shape == (3, 2) and not xbar.any() and not ubar.any()


def test_motion_model_protocol_has_the_batched_methods():
    from og_planner.core.models.motion_model import MotionModel

    for name in ("rollout", "jacobians", "state_vjp", "jacobian_vjp", "max_step",
                 "straight_line_controls"):
        assert callable(getattr(MotionModel, name, None)), name
    assert isinstance(Unicycle(), MotionModel) and isinstance(SingleIntegrator(), MotionModel)

    class PerPointOnly:  # f, A, B, G only: not a MotionModel any more
        name, n_x, n_u, n_w = "p", 2, 2, 2

        def f(self, x, u, w=None):
            return x

        A = B = G = f

    assert not isinstance(PerPointOnly(), MotionModel)


@pytest.mark.parametrize("kind", ["range", "range_squared", "bearing"])
@pytest.mark.parametrize("coeff", [0.0, 0.2])
def test_observation_derivatives_match_fd(kind, coeff):
    rng = np.random.default_rng(RNG_SEED)
    lm = rng.normal(size=(3, 2))
    obs = make_observation_model(kind, lm, 0.1, landmark_ids=[7, 8, 9], distance_coeff=coeff)
    X = rng.normal(size=(4, 3)) * 2.0
    H, Hess, R, dR = obs.derivatives(X)
    for t in range(4):
        x = X[t]
        Hfull = obs.H(x)
        assert Hfull.shape == (3, 3) and np.all(Hfull[:, 2] == 0.0)
        np.testing.assert_allclose(Hfull, _fd_jac(obs.h, x), atol=1e-7)
        np.testing.assert_allclose(H[t], Hfull[:, :2], atol=1e-14)
        for i in range(3):
            hess_fd = _fd_jac(lambda y: obs.H(np.r_[y, 0.0])[i, :2], x[:2])
            np.testing.assert_allclose(Hess[t, i], hess_fd, atol=1e-6)
            np.testing.assert_allclose(
                dR[t, i], _fd_jac(lambda y: obs.R(np.r_[y, 0.0])[i, i], x[:2]), atol=1e-7
            )
        np.testing.assert_allclose(np.diag(obs.R(x)), R[t], atol=1e-14)
        np.testing.assert_array_equal(obs.M(x), np.eye(3))


def test_paper_jacobians_closed_form():
    obs_r = make_observation_model("range", [[0.0, 0.0]], 0.1)
    obs_r2 = make_observation_model("range_squared", [[0.0, 0.0]], 0.1)
    x = np.array([3.0, 4.0])
    np.testing.assert_allclose(obs_r.H(x), [[0.6, 0.8]])  # (x/r, y/r)
    np.testing.assert_allclose(obs_r2.H(x), [[3.0, 4.0]])  # (x, y)
    np.testing.assert_allclose(obs_r2.h(x), [12.5])  # r^2 / 2


@pytest.mark.parametrize("kind", ["range", "bearing"])
def test_singularity_on_landmark_raises(kind):
    obs = make_observation_model(kind, [[1.0, 2.0], [0.5, 0.5]], 0.1, landmark_ids=[4, 11])
    with pytest.raises(ObservationSingularityError) as info:
        obs.H(np.array([0.5, 0.5]))
    assert info.value.landmark_id == 11
    assert "landmark 11" in str(info.value) and "0.5" in str(info.value)
    assert isinstance(info.value, ProblemError)


def test_range_squared_defined_on_landmark():
    obs = make_observation_model("range_squared", [[0.5, 0.5]], 0.1)
    np.testing.assert_array_equal(obs.H(np.array([0.5, 0.5])), [[0.0, 0.0]])


def test_registry_names():
    assert make_motion_model("single_integrator").n_x == 2
    assert make_motion_model("unicycle", dt=0.1).dt == 0.1
    with pytest.raises(ProblemError, match="motion_model = 'car'"):
        make_motion_model("car")
    with pytest.raises(ProblemError, match="observation_model = 'sonar'"):
        make_observation_model("sonar", [[0, 0]], 0.1)
    with pytest.raises(ProblemError, match="measurement_noise"):
        make_observation_model("range", [[0, 0]], 0.0)
    with pytest.raises(ProblemError, match="landmarks"):
        make_observation_model("range", np.zeros((0, 2)), 0.1)


@pytest.mark.parametrize('kind', ['range', 'range_squared', 'bearing'])
def test_batched_linearization_is_the_per_state_one(kind):
    """``linearize`` of N states: ``h``, ``H``, ``diag R`` of each, and where ``H`` is defined."""
    obs = make_observation_model(kind, [[0.0, 0.0], [1.0, 2.0]], 0.1, distance_coeff=0.05)
    X = np.array([[0.3, -0.4], [1.0, 2.0], [-2.0, 0.5]])  # the second on landmark 1
    h, H, R, defined = obs.linearize(X)
    np.testing.assert_allclose(h, [obs.h(x) for x in X], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(R, [np.diag(obs.R(x)) for x in X], rtol=1e-12, atol=1e-15)
    assert defined.tolist() == [True, kind == 'range_squared', True]
    for i in np.flatnonzero(defined):
        np.testing.assert_allclose(H[i], obs.H(X[i]), rtol=1e-12, atol=1e-15)
    assert obs.measurable(X).tolist() == [True, kind != 'bearing', True]
