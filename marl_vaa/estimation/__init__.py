"""State estimation on board one UAV: pure, batched torch functions ([B, N, ...] tensors)."""

from .kalman import (
    constant_velocity,
    kalman_predict,
    kalman_update,
    predict_position,
    steady_state_gain,
)

__all__ = ["constant_velocity", "kalman_predict", "kalman_update", "predict_position", "steady_state_gain"]
