"""The per-UAV Kalman filter against the discrete algebraic Riccati equation."""

import math

import pytest
import torch

from marl_vaa.estimation import constant_velocity, kalman_predict, kalman_update, predict_position, steady_state_gain


def _run_filter(F, H, Q, R, steps=400, batch=3):
    g = torch.Generator().manual_seed(0)
    n, m = F.shape[0], H.shape[0]
    x = torch.zeros(batch, n, dtype=torch.float64)
    P = torch.eye(n, dtype=torch.float64).expand(batch, n, n).clone() * 10.0
    K = None
    for _ in range(steps):
        x, P = kalman_predict(x, P, F, Q)
        z = torch.randn(batch, m, generator=g, dtype=torch.float64)
        x, P, K = kalman_update(x, P, z, H, R)
    return K, P


def test_scalar_random_walk_gain_matches_closed_form_riccati():
    # x_{t+1} = x_t + w (var q), z = x + e (var r): predicted P solves P^2 - q P - q r = 0
    q, r = 0.3, 2.0
    F = torch.eye(1, dtype=torch.float64)
    H = torch.eye(1, dtype=torch.float64)
    K, _ = _run_filter(F, H, q * F, r * H)
    p_pred = (q + math.sqrt(q * q + 4 * q * r)) / 2
    assert K[0, 0, 0].item() == pytest.approx(p_pred / (p_pred + r), rel=1e-9)


@pytest.mark.parametrize("with_velocity", [False, True])
def test_constant_velocity_gain_matches_scipy_dare(with_velocity):
    linalg = pytest.importorskip("scipy.linalg")
    F, Q = constant_velocity(0.5, 0.2)
    if with_velocity:
        H, R = torch.eye(2, dtype=torch.float64), torch.diag(torch.tensor([1e-4, 4e-4], dtype=torch.float64))
    else:
        H, R = torch.tensor([[1.0, 0.0]], dtype=torch.float64), torch.tensor([[1e-4]], dtype=torch.float64)
    # filter DARE: P = F P F' - F P H' (H P H' + R)^-1 H P F' + Q  (scipy's control form with A = F', B = H')
    P = torch.as_tensor(linalg.solve_discrete_are(F.T.numpy(), H.T.numpy(), Q.numpy(), R.numpy()))
    K_dare = P @ H.T @ torch.linalg.inv(H @ P @ H.T + R)
    K_run, P_run = _run_filter(F, H, Q, R)
    # the filter's updated covariance is the Riccati P after one update; its gain is the same for every env
    assert torch.allclose(K_run, K_dare.expand_as(K_run), rtol=1e-7, atol=1e-10)
    K_iter, P_iter = steady_state_gain(F, H, Q, R)
    assert torch.allclose(K_iter, K_dare, rtol=1e-7, atol=1e-10)
    assert torch.allclose(P_iter, P, rtol=1e-7, atol=1e-12)


def test_predict_position_matches_predict_step():
    F, Q = constant_velocity(0.3, 0.5)
    x = torch.tensor([[1.0, -2.0]], dtype=torch.float64)
    P = torch.tensor([[[0.2, 0.05], [0.05, 0.1]]], dtype=torch.float64)
    x1, P1 = kalman_predict(x, P, F, Q)
    mean, var = predict_position(x, P, torch.tensor([0.0, 0.3], dtype=torch.float64), 0.5)
    assert mean[0].tolist() == pytest.approx([1.0, x1[0, 0].item()])
    assert var[0].tolist() == pytest.approx([0.2, P1[0, 0, 0].item()])


def test_bad_model_parameters_are_named():
    with pytest.raises(ValueError, match="q must be >= 0"):
        constant_velocity(0.5, -1.0)
    with pytest.raises(ValueError, match="h must be >= 0"):
        constant_velocity(-0.5, 1.0)
