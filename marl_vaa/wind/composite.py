"""Composite wind models: time schedules and per-episode randomised wind type / speed."""
from __future__ import annotations

import math
from typing import Sequence

import torch

from .base import WindModel, check_float, check_range
from .registry import BASIC_WIND_MODELS, DEFAULT_RANDOM_TYPES, make_basic_wind

__all__ = ["WindSchedule", "RandomWindSchedule", "RandomWind"]


def _select(outputs: list[torch.Tensor], idx: torch.Tensor) -> torch.Tensor:
    """Per-env selection: outputs M x [B,N,3], idx [B] (long) -> [B,N,3]."""
    stacked = torch.stack(outputs, dim=0)                      # [M,B,N,3]
    B, N = stacked.shape[1], stacked.shape[2]
    return stacked.gather(0, idx.view(1, B, 1, 1).expand(1, B, N, 3)).squeeze(0)


class _Composite(WindModel):
    """Holds sub-models that share n_envs / n_uavs / device / dtype; tracks the active model per env."""

    def __init__(self, models: Sequence[WindModel]):
        models = list(models)
        if not models or not all(isinstance(m, WindModel) for m in models):
            raise ValueError("models must be a non-empty sequence of WindModel instances")
        m0 = models[0]
        for m in models[1:]:
            if (m.n_envs, m.n_uavs) != (m0.n_envs, m0.n_uavs):
                raise ValueError("all sub-models must have the same n_envs and n_uavs")
        super().__init__(m0.n_envs, m0.n_uavs, device=m0.device, dtype=m0.dtype,
                         speed=m0.speed, direction=m0.direction)
        self.models = models
        self.active = torch.zeros(self.n_envs, dtype=torch.long, device=self.device)

    def set_wind(self, speed=None, direction=None, env_mask=None):
        """Set mean speed (m/s) / direction (rad) of every sub-model for the masked envs."""
        for m in self.models:
            m.set_wind(speed, direction, env_mask)
        super().set_wind(speed, direction, env_mask)

    def _update_active(self, idx: torch.Tensor) -> None:
        self.active = idx
        sp = torch.stack([m.speed for m in self.models])        # [M,B]
        di = torch.stack([m.direction for m in self.models])
        self.speed = sp.gather(0, idx[None]).squeeze(0)
        self.direction = di.gather(0, idx[None]).squeeze(0)

    def _reset_models(self, env_mask, positions, generator):
        for m in self.models:
            m.reset(env_mask, positions, generator)

    def _active_index(self, t: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def __call__(self, positions, t, dt, generator):
        """Evaluate (and advance) every sub-model; return the active one's wind (m/s) [B,N,3] per env."""
        outs = [m(positions, t, dt, generator) for m in self.models]
        idx = self._active_index(t)
        self._update_active(idx)
        return _select(outs, idx)


class WindSchedule(_Composite):
    """Switch among wind models at fixed times: ``WindSchedule([(t_start_s, model), ...])``.

    At time t the active model is the last one with t_start <= t (the first one before the
    first t_start). All sub-models are advanced every call and reset at episode start.
    """

    name = "schedule"

    def __init__(self, segments: Sequence[tuple[float, WindModel]]):
        segments = list(segments)
        if not segments:
            raise ValueError("segments must be a non-empty list of (t_start_s, model)")
        times = [check_float("segments t_start", s[0], 0.0) for s in segments]
        if any(b < a for a, b in zip(times, times[1:])):
            raise ValueError(f"segments t_start must be non-decreasing, got {times}")
        super().__init__([s[1] for s in segments])
        self.t_starts = torch.tensor(times, device=self.device, dtype=torch.float64)

    def reset(self, env_mask, positions, generator):
        """Reset every sub-model for the masked envs."""
        self._reset_models(env_mask, positions, generator)

    def _active_index(self, t):
        k = (self.t_starts[None, :] <= t.to(torch.float64)[:, None]).sum(dim=1) - 1
        return k.clamp(min=0).to(torch.long)


class RandomWindSchedule(_Composite):
    """Switch among ``models`` at random times within an episode.

    At reset, per env: switch times form a Poisson process with mean interval ``mean_dwell``
    (s), at most ``max_switches`` switches; the model of each segment is drawn uniformly.
    """

    name = "random_schedule"

    def __init__(self, models: Sequence[WindModel], *, mean_dwell: float = 25.0, max_switches: int = 16):
        super().__init__(models)
        self.mean_dwell = check_float("mean_dwell", mean_dwell, 0.0, 1e6, lo_open=True)
        if int(max_switches) < 0:
            raise ValueError(f"max_switches must be >= 0, got {max_switches}")
        self.max_switches = int(max_switches)
        K = self.max_switches
        self.switch_times = torch.full((self.n_envs, K), math.inf, device=self.device, dtype=torch.float64)
        self.segment_types = torch.zeros(self.n_envs, K + 1, dtype=torch.long, device=self.device)

    def reset(self, env_mask, positions, generator):
        """Draw switch times and segment types, and reset every sub-model, for the masked envs."""
        m = self._mask(env_mask)
        K, M = self.max_switches, len(self.models)
        u = torch.rand((self.n_envs, K), generator=generator, device=generator.device,
                       dtype=torch.float64).to(self.device)
        times = torch.cumsum(-self.mean_dwell * torch.log1p(-u), dim=1)
        types = torch.randint(M, (self.n_envs, K + 1), generator=generator,
                              device=generator.device).to(self.device)
        self.switch_times = torch.where(m[:, None], times, self.switch_times)
        self.segment_types = torch.where(m[:, None], types, self.segment_types)
        self._reset_models(env_mask, positions, generator)

    def _active_index(self, t):
        seg = (self.switch_times <= t.to(torch.float64)[:, None]).sum(dim=1)
        return self.segment_types.gather(1, seg[:, None]).squeeze(1)


def _weights(values, n: int) -> tuple:
    """``values`` as a tuple of ``n`` finite floats >= 0 that are not all 0 (ValueError naming what is wrong)."""
    try:
        w = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"type_weights must be a list of {n} numbers >= 0, got {values!r}") from None
    if len(w) != n or not all(math.isfinite(v) and v >= 0 for v in w) or sum(w) <= 0:
        raise ValueError(f"type_weights must be {n} finite numbers >= 0 (one per type), not all 0; got {list(values)}")
    return w


class RandomWind(_Composite):
    """Per env and per episode: draw the wind TYPE from ``types`` and the speed ~ U(speed_range).

    Holds one instance of each type, evaluates all, selects per env.

    Args:
        types: basic wind model names (``registry.BASIC_WIND_MODELS``), default
            ``registry.DEFAULT_RANDOM_TYPES`` (every basic model).
        speed_range: (lo, hi) mean wind speed (m/s), default (0, 10).
        direction_range: (lo, hi) direction (rad) drawn uniformly, or None to keep ``direction``.
        type_params: optional {name: {param: value}} passed to each sub-model.
        type_weights: optional relative weights of ``types`` (same length, >= 0, not all 0): the type of
            an episode is drawn with probability weight / sum; None (default) draws them uniformly.
        direction: fixed direction (rad) when ``direction_range`` is None.
        speed: ignored except as the speed before the first reset (accepted so that
            ``make_wind(name, ..., speed=...)`` works for every name); the mid-range by default.
    """

    name = "random"
    DEFAULT_TYPES = DEFAULT_RANDOM_TYPES

    def __init__(self, n_envs, n_uavs, *, device="cpu", dtype=torch.float32, types=DEFAULT_TYPES,
                 speed_range=(0.0, 10.0), direction_range=None, direction=0.0, speed=None, type_params=None,
                 type_weights=None):
        types = tuple(types)
        if not types:
            raise ValueError("types must be non-empty")
        self.type_weights = None if type_weights is None else _weights(type_weights, len(types))
        bad = [t for t in types if t not in BASIC_WIND_MODELS]
        if bad:
            raise ValueError(f"random wind types must be basic wind models, got {', '.join(map(repr, bad))}; "
                             f"allowed: {', '.join(BASIC_WIND_MODELS)}")
        self.speed_range = check_range("speed_range", speed_range, 0.0, 200.0)
        self.direction_range = None if direction_range is None else check_range("direction_range", direction_range)
        type_params = dict(type_params or {})
        bad = set(type_params) - set(types)
        if bad:
            raise ValueError(f"type_params has keys not in types: {sorted(bad)}")
        if speed is None:
            speed = 0.5 * (self.speed_range[0] + self.speed_range[1])
        models = [make_basic_wind(n, n_envs, n_uavs, device=device, dtype=dtype,
                            **{"speed": speed, "direction": direction, **type_params.get(n, {})}) for n in types]
        super().__init__(models)
        self.types = types

    @property
    def type_index(self) -> torch.Tensor:
        """Index into ``types`` of the wind type of each env, [B] long."""
        return self.active

    def reset(self, env_mask, positions, generator):
        """Draw type, speed (and direction) for the masked envs, then reset every sub-model."""
        m = self._mask(env_mask)
        if self.type_weights is None:
            idx = torch.randint(len(self.models), (self.n_envs,), generator=generator, device=generator.device)
        else:
            probs = torch.tensor(self.type_weights, dtype=torch.float64, device=generator.device)
            idx = torch.multinomial(probs, self.n_envs, replacement=True, generator=generator)
        idx = idx.to(self.device)
        lo, hi = self.speed_range
        speed = lo + (hi - lo) * self._rand((self.n_envs,), generator)
        direction = None
        if self.direction_range is not None:
            a, b = self.direction_range
            direction = a + (b - a) * self._rand((self.n_envs,), generator)
        self.set_wind(speed, direction, m)
        self._reset_models(m, positions, generator)
        self._update_active(torch.where(m, idx, self.active))

    def _active_index(self, t):
        return self.active
