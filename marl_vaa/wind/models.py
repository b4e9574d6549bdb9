"""Deterministic and paper wind models: constant, shear, the paper's "turbulent" model, 1-cosine gust."""
from __future__ import annotations

import math

import torch

from .base import M_PER_FT, WindModel, check_range, check_float

__all__ = ["ConstantWind", "ShearWind", "PaperTurbulenceWind", "GustWind",
           "log_profile", "power_profile", "one_minus_cosine"]

#: MIL-F-8785C reference height of W20: 20 ft, in metres.
Z_REF_20FT = 20.0 * M_PER_FT
#: MIL-F-8785C roughness length for the log law, 0.15 ft (flight phase C), in metres.
Z0_DEFAULT = 0.15 * M_PER_FT


def log_profile(z: torch.Tensor, z0: float, z_ref: float) -> torch.Tensor:
    """Log-law factor ln(z/z0)/ln(z_ref/z0) (dimensionless); z (m) clamped to >= z0 so the factor is >= 0."""
    zc = torch.clamp(z, min=z0)
    return torch.log(zc / z0) / math.log(z_ref / z0)


def power_profile(z: torch.Tensor, z_ref: float, alpha: float = 1.0 / 7.0) -> torch.Tensor:
    """Power-law factor (z/z_ref)^alpha (dimensionless); z (m) clamped to >= 0."""
    return torch.clamp(z, min=0.0).div(z_ref).pow(alpha)


def one_minus_cosine(x: torch.Tensor, v_m, d_m) -> torch.Tensor:
    """MIL-F-8785C discrete gust (m/s): 0 for x<0, (v_m/2)(1-cos(pi x/d_m)) for 0<=x<=d_m, v_m beyond.

    x: distance (m) the gust front has travelled past the point; d_m: gust length (m); v_m: amplitude (m/s).
    """
    xc = torch.clamp(x, min=0.0)
    ramp = 0.5 * v_m * (1.0 - torch.cos(math.pi * torch.clamp(xc / d_m, max=1.0)))
    return torch.where(x < 0, torch.zeros_like(ramp), ramp)


class ConstantWind(WindModel):
    """Uniform wind of magnitude ``speed`` (m/s) blowing toward ``direction`` (rad)."""

    name = "constant"

    def __call__(self, positions, t, dt, generator):
        """Wind (m/s) [B,N,3]: the same vector for every UAV of an env."""
        return self.mean_uniform().expand(positions.shape[0], positions.shape[1], 3).to(positions.dtype)


class ShearWind(WindModel):
    """Horizontal wind whose speed (m/s) depends on altitude z (m), along ``direction``.

    profile="linear" (the paper): V(z) = speed + shear_rate * z, z clamped to >= 0.
    profile="log":   V(z) = speed * ln(z/z0) / ln(z_ref/z0)  (speed = wind at z_ref).
    profile="power": V(z) = speed * (z/z_ref)^(1/7)          (speed = wind at z_ref).

    Args:
        shear_rate: k_w in 1/s for the linear profile (>= 0, default 0.02).
        z0: roughness length (m, > 0) for the log law, default 0.15 ft = 0.0457 m (MIL-F-8785C).
        z_ref: reference height (m, > z0), default 20 ft = 6.096 m (MIL-F-8785C W20 height).
        alpha: power-law exponent, default 1/7.
    """

    name = "shear"
    param_names = ("speed", "direction", "profile", "shear_rate", "z0", "z_ref", "alpha")
    PROFILES = ("linear", "log", "power")

    def __init__(self, n_envs, n_uavs, *, device="cpu", dtype=torch.float32, speed=5.0, direction=0.0,
                 profile="linear", shear_rate=0.02, z0=Z0_DEFAULT, z_ref=Z_REF_20FT, alpha=1.0 / 7.0):
        super().__init__(n_envs, n_uavs, device=device, dtype=dtype, speed=speed, direction=direction)
        if profile not in self.PROFILES:
            raise ValueError(f"profile must be one of {self.PROFILES}, got {profile!r}")
        self.profile = profile
        self.shear_rate = check_float("shear_rate", shear_rate, 0.0, 10.0)
        self.z0 = check_float("z0", z0, 0.0, 100.0, lo_open=True)
        self.z_ref = check_float("z_ref", z_ref, self.z0, 1e4, lo_open=True)
        self.alpha = check_float("alpha", alpha, 0.0, 1.0)

    def speed_at(self, z: torch.Tensor) -> torch.Tensor:
        """Horizontal wind speed (m/s) [B,N] at altitudes z (m) [B,N]."""
        s = self.speed[:, None].to(z.dtype)
        if self.profile == "linear":
            return s + self.shear_rate * torch.clamp(z, min=0.0)
        if self.profile == "log":
            return s * log_profile(z, self.z0, self.z_ref)
        return s * power_profile(z, self.z_ref, self.alpha)

    def __call__(self, positions, t, dt, generator):
        """Wind (m/s) [B,N,3] = V(z) * unit_along."""
        v = self.speed_at(positions[..., 2])
        return v[..., None] * self.unit_along()[:, None, :].to(positions.dtype)


class PaperTurbulenceWind(WindModel):
    """The paper's "turbulent" wind: V(z,t) = speed*ln(z/z0)/ln(z_ref/z0) + sigma_V*sin(omega t + phi_i).

    Horizontal, along ``direction``; phi_i ~ U[0, 2 pi) per UAV, redrawn each episode.

    Args:
        speed: V_ref (m/s), the mean wind at z_ref.
        z0: roughness length (m), default 0.0457 m (0.15 ft, MIL-F-8785C).
        z_ref: reference height (m), default 6.096 m (20 ft, MIL-F-8785C).
        sigma_V: sinusoid amplitude (m/s, >= 0), default 0.5 (our choice).
        omega: angular frequency (rad/s, >= 0), default 2*pi/10 (10 s period, our choice).
    """

    name = "paper_turbulence"
    param_names = ("speed", "direction", "z0", "z_ref", "sigma_V", "omega")

    def __init__(self, n_envs, n_uavs, *, device="cpu", dtype=torch.float32, speed=5.0, direction=0.0,
                 z0=Z0_DEFAULT, z_ref=Z_REF_20FT, sigma_V=0.5, omega=2 * math.pi / 10.0):
        super().__init__(n_envs, n_uavs, device=device, dtype=dtype, speed=speed, direction=direction)
        self.z0 = check_float("z0", z0, 0.0, 100.0, lo_open=True)
        self.z_ref = check_float("z_ref", z_ref, self.z0, 1e4, lo_open=True)
        self.sigma_V = check_float("sigma_V", sigma_V, 0.0, 100.0)
        self.omega = check_float("omega", omega, 0.0, 1e3)
        self.phase = self._zeros(self.n_envs, self.n_uavs)

    def reset(self, env_mask, positions, generator):
        """Redraw the per-UAV phases phi ~ U[0, 2 pi) for the masked envs."""
        m = self._mask(env_mask)
        phi = 2 * math.pi * self._rand((self.n_envs, self.n_uavs), generator)
        self.phase = torch.where(m[:, None], phi, self.phase)

    def mean_speed_at(self, z: torch.Tensor) -> torch.Tensor:
        """Log-profile mean speed (m/s) [B,N] at altitude z (m)."""
        return self.speed[:, None].to(z.dtype) * log_profile(z, self.z0, self.z_ref)

    def __call__(self, positions, t, dt, generator):
        """Wind (m/s) [B,N,3] along ``direction``."""
        v = self.mean_speed_at(positions[..., 2])
        v = v + self.sigma_V * torch.sin(self.omega * t.to(positions.dtype)[:, None] + self.phase)
        return v[..., None] * self.unit_along()[:, None, :].to(positions.dtype)


class GustWind(WindModel):
    """Mean wind plus a MIL-F-8785C 1-cosine discrete gust along the wind direction.

    The gust front starts at the upwind edge of the swarm (the reset positions) at time
    ``gust_start`` and moves downwind at V_f = max(speed, 1 m/s). For UAV i,
    x_i(t) = V_f (t - t_start) - (r_i - r_upwind) . e_wind and the gust speed is
    one_minus_cosine(x_i, gust_amplitude, gust_length).

    Args:
        gust_amplitude: V_m (m/s, >= 0), default 3.0 (our choice).
        gust_length: d_m (m, > 0), default 50.0 (our choice: the swarm extent).
        gust_start: start time (s, >= 0), float, or (lo, hi) for a uniform random draw per
            episode; default (10, 60) (our choice, inside the 100 s episode).
        gust_axis: "along" (gust along the wind, default) or "vertical".
    """

    name = "gust"
    param_names = ("speed", "direction", "gust_amplitude", "gust_length", "gust_start", "gust_axis")

    def __init__(self, n_envs, n_uavs, *, device="cpu", dtype=torch.float32, speed=5.0, direction=0.0,
                 gust_amplitude=3.0, gust_length=50.0, gust_start=(10.0, 60.0), gust_axis="along"):
        super().__init__(n_envs, n_uavs, device=device, dtype=dtype, speed=speed, direction=direction)
        self.gust_amplitude = check_float("gust_amplitude", gust_amplitude, 0.0, 100.0)
        self.gust_length = check_float("gust_length", gust_length, 0.0, 1e5, lo_open=True)
        if isinstance(gust_start, (tuple, list)):
            self.gust_start_range = check_range("gust_start", gust_start, 0.0, 1e6)
        else:
            v = check_float("gust_start", gust_start, 0.0, 1e6)
            self.gust_start_range = (v, v)
        if gust_axis not in ("along", "vertical"):
            raise ValueError(f"gust_axis must be 'along' or 'vertical', got {gust_axis!r}")
        self.gust_axis = gust_axis
        self.t_start = torch.full((self.n_envs,), self.gust_start_range[0], device=self.device, dtype=self.dtype)
        self.s_upwind = self._zeros(self.n_envs)

    def reset(self, env_mask, positions, generator):
        """Draw gust start times and place the front at the swarm's upwind edge for the masked envs."""
        m = self._mask(env_mask)
        lo, hi = self.gust_start_range
        ts = lo + (hi - lo) * self._rand((self.n_envs,), generator)
        self.t_start = torch.where(m, ts, self.t_start)
        s = (positions.to(self.dtype) * self.unit_along()[:, None, :]).sum(-1).amin(dim=1)
        self.s_upwind = torch.where(m, s, self.s_upwind)

    def gust_distance(self, positions, t) -> torch.Tensor:
        """Distance x (m) [B,N] the gust front has travelled past each UAV."""
        vf = torch.clamp(self.speed, min=1.0)
        front = self.s_upwind + vf * (t.to(self.dtype) - self.t_start)
        s = (positions * self.unit_along()[:, None, :].to(positions.dtype)).sum(-1)
        return front[:, None].to(positions.dtype) - s

    def __call__(self, positions, t, dt, generator):
        """Wind (m/s) [B,N,3] = mean wind + gust."""
        g = one_minus_cosine(self.gust_distance(positions, t), self.gust_amplitude, self.gust_length)
        axis = self.unit_along() if self.gust_axis == "along" else \
            torch.tensor([0.0, 0.0, 1.0], device=self.device, dtype=self.dtype).expand(self.n_envs, 3)
        return (self.mean_uniform().to(positions.dtype)
                + g[..., None] * axis[:, None, :].to(positions.dtype))
