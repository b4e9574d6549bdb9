"""State estimation on board one UAV: pure, batched torch functions ([B, N, ...] tensors) and the filters
built from them."""

from .kalman import (
    constant_velocity,
    kalman_predict,
    kalman_update,
    predict_position,
    steady_state_gain,
)
from .tracker import DEFAULT_ACCEL_PSD, SwarmTracker, expected_phasor, predicted_phase_errors

__all__ = ["constant_velocity", "kalman_predict", "kalman_update", "predict_position", "steady_state_gain",
           "DEFAULT_ACCEL_PSD", "SwarmTracker", "expected_phasor", "predicted_phase_errors"]
