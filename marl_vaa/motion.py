"""Swarm deployment, UAV motion under wind, and separation counting (batched torch).

Shapes: positions / velocities ``[B, N, 3]`` (m, m/s; z = altitude up), time ``t`` ``[B]`` (s).
See docs/wind_and_motion.md for equations and defaults.
"""
from __future__ import annotations

import math

import torch

from .wind.base import WindModel, check_range, check_float
from .physics.array import pair_distances

__all__ = ["deploy_swarm", "check_packable", "separation_violations", "MotionModel", "DriftMotion",
           "HoldMotion", "MixedMotion", "make_motion", "MOTION_MODELS", "PACKING_DENSITY"]

#: Kepler bound on the density of a sphere packing, pi / sqrt(18) ~ 0.7405.
PACKING_DENSITY = math.pi / math.sqrt(18.0)


def check_packable(n_uavs: int, x_range=(0.0, 50.0), y_range=(0.0, 50.0), z_range=(30.0, 50.0),
                   d_min: float = 0.5) -> None:
    """Raise ValueError if ``n_uavs`` points with pairwise distance >= ``d_min`` (m) obviously cannot fit.

    Balls of radius d_min/2 around the points lie in the box enlarged by d_min/2 on every side,
    so n * (pi/6) d_min^3 <= 0.7405 * (Lx + d_min)(Ly + d_min)(Lz + d_min) is necessary.
    """
    n = int(n_uavs)
    if n < 1:
        raise ValueError(f"n_uavs must be >= 1, got {n_uavs}")
    d = check_float("d_min", d_min, 0.0, 1e6)
    lx, ly, lz = (b - a for a, b in (check_range("x_range", x_range), check_range("y_range", y_range),
                                     check_range("z_range", z_range)))
    need = n * math.pi / 6.0 * d ** 3
    avail = PACKING_DENSITY * (lx + d) * (ly + d) * (lz + d)
    if n > 1 and need > avail:
        raise ValueError(
            f"cannot place {n} UAVs with d_min={d} m in a {lx} x {ly} x {lz} m box: the balls need "
            f"{need:.4g} m^3 but at most {avail:.4g} m^3 (packing density {PACKING_DENSITY:.4f}) is available")


def separation_violations(positions: torch.Tensor, d_min: float) -> torch.Tensor:
    """Number of UAV pairs (i < j) closer than ``d_min`` (m), per env: LongTensor [B]."""
    d = pair_distances(positions)
    n = positions.shape[1]
    upper = torch.triu(torch.ones(n, n, dtype=torch.bool, device=positions.device), diagonal=1)
    return ((d < d_min) & upper).sum(dim=(1, 2)).to(torch.long)


def deploy_swarm(n_envs: int, n_uavs: int, *, x_range=(0.0, 50.0), y_range=(0.0, 50.0), z_range=(30.0, 50.0),
                 d_min: float = 0.5, generator: torch.Generator, device=None, dtype=torch.float32,
                 max_tries: int = 1000) -> torch.Tensor:
    """Uniform random UAV positions (m) [B, N, 3] in the box with all pairwise distances >= d_min.

    Batched rejection: every round, each UAV that is closer than d_min to a lower-indexed UAV is
    redrawn, until none is left (RuntimeError after ``max_tries`` rounds).
    Randomness comes from ``generator`` (drawn on its device); output on ``device`` (default: the
    generator's device).
    """
    check_packable(n_uavs, x_range, y_range, z_range, d_min)
    dev = generator.device if device is None else torch.device(device)
    lo = torch.tensor([x_range[0], y_range[0], z_range[0]], dtype=dtype, device=dev)
    span = torch.tensor([x_range[1] - x_range[0], y_range[1] - y_range[0], z_range[1] - z_range[0]],
                        dtype=dtype, device=dev)

    def draw():
        u = torch.rand((n_envs, n_uavs, 3), generator=generator, device=generator.device, dtype=dtype)
        return lo + span * u.to(dev)

    pos = draw()
    lower = torch.tril(torch.ones(n_uavs, n_uavs, dtype=torch.bool, device=dev), diagonal=-1)
    for _ in range(int(max_tries)):
        bad = ((pair_distances(pos) < d_min) & lower).any(dim=2)          # [B,N]: conflicts with an earlier UAV
        if not bool(bad.any()):
            return pos
        pos = torch.where(bad[..., None], draw(), pos)
    n_bad = int(((pair_distances(pos) < d_min) & lower).any(dim=2).sum())
    raise RuntimeError(
        f"deploy_swarm: could not place {n_uavs} UAVs with d_min={d_min} m in x{tuple(x_range)} "
        f"y{tuple(y_range)} z{tuple(z_range)} after max_tries={max_tries} rounds ({n_bad} UAVs still "
        f"violate); use a larger box, a smaller d_min or more max_tries")


def carried(x: torch.Tensor, w: torch.Tensor, h: float, z_range) -> torch.Tensor:
    """Positions (m) [B,N,3] after one explicit Euler substep of ``h`` s carried by the wind ``w`` (m/s),
    the altitude clamped to ``z_range`` (m)."""
    lo, hi = z_range
    x = x + h * w
    return torch.cat([x[..., :2], x[..., 2:].clamp(lo, hi)], dim=-1)


class MotionModel:
    """Advances UAV positions (m) under a :class:`~marl_vaa.wind.WindModel`.

    Args:
        n_envs, n_uavs: batch sizes B, N.
        device, dtype: torch device / dtype of the state.
        z_range: allowed altitude (m); z is clamped to it after every substep.
        substeps: integration substeps per ``step`` (wind evaluated at each).
    """

    name = "base"

    def __init__(self, n_envs: int, n_uavs: int, *, device="cpu", dtype=torch.float32,
                 z_range=(30.0, 50.0), substeps: int = 2):
        self.n_envs, self.n_uavs = int(n_envs), int(n_uavs)
        self.device, self.dtype = torch.device(device), dtype
        self.z_range = check_range("z_range", z_range)
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.substeps = int(substeps)

    def _mask(self, env_mask) -> torch.Tensor:
        if env_mask is None:
            return torch.ones(self.n_envs, dtype=torch.bool, device=self.device)
        return torch.as_tensor(env_mask, device=self.device).to(torch.bool).reshape(-1)

    def reset(self, env_mask: torch.Tensor, positions: torch.Tensor) -> None:
        """Start a new episode for the masked envs at ``positions`` [B,N,3] (m)."""
        return None

    def reseed(self) -> None:
        """Forget the episode history (a seeded reset of the core: the same seed replays the same episodes)."""
        return None

    def true_velocity(self, wind: torch.Tensor) -> torch.Tensor:
        """True UAV velocities (m/s) [B,N,3], given ``wind`` [B,N,3] (m/s), the wind the UAVs felt last."""
        raise NotImplementedError

    def step(self, positions: torch.Tensor, wind: WindModel, t: torch.Tensor, dt: float,
             generator: torch.Generator) -> torch.Tensor:
        """New positions (m) [B,N,3] after ``dt`` seconds starting at time ``t`` [B] (s)."""
        raise NotImplementedError


class DriftMotion(MotionModel):
    """The paper's model: UAVs are carried by the wind, dx/dt = wind(x, t) (explicit Euler substeps)."""

    name = "drift"

    def true_velocity(self, wind):
        """A drifting UAV moves with the wind that carries it (m/s)."""
        return wind

    def step(self, positions, wind, t, dt, generator):
        """Positions (m) after ``dt`` s: x += h * wind(x, t_k) for each of the ``substeps`` substeps h."""
        h = float(dt) / self.substeps
        x = positions
        for k in range(self.substeps):
            x = carried(x, wind(x, t + k * h, h, generator), h, self.z_range)
        return x


class HoldMotion(MotionModel):
    """Position hold of a multirotor under aerodynamic drag with a saturated PID controller.

    m dv/dt = 0.5 rho CdA |w - v| (w - v) + m a_c,
    a_c = sat_{a_max}(K_p e - K_d v + K_i int e dt),  e = target - x   (gravity assumed compensated).
    Gains by pole placement: (s^2 + 2 zeta omega_n s + omega_n^2)(s + p), p = integral_ratio * omega_n:
    K_p = omega_n^2 + 2 zeta omega_n p, K_d = 2 zeta omega_n + p, K_i = omega_n^2 p.
    Semi-implicit Euler per substep. Anti-windup: |K_i int e| <= a_max per axis.

    Args:
        mass: kg (default 1.5). rho: air density kg/m^3 (1.225). cda: drag area Cd*A in m^2 (0.04:
            0.61 N at 5 m/s, 2.45 N at 10 m/s). omega_n: rad/s (0.5). zeta: damping (0.9).
        integral_ratio: p / omega_n (0.25). a_max: controller acceleration limit m/s^2 (7, ~35 deg tilt).
        trim: if True (default), at the first step after a reset the integral state is set so that the
            controller already cancels the drag of the wind met there (the craft was hovering, trimmed,
            before the episode started); False starts from a zero integral (a step-wind transient).
    """

    name = "hold"

    def __init__(self, n_envs, n_uavs, *, device="cpu", dtype=torch.float32, z_range=(30.0, 50.0),
                 substeps=2, mass=1.5, rho=1.225, cda=0.04, omega_n=0.5, zeta=0.9, integral_ratio=0.25,
                 a_max=7.0, trim=True):
        super().__init__(n_envs, n_uavs, device=device, dtype=dtype, z_range=z_range, substeps=substeps)
        self.trim = bool(trim)
        self.mass = check_float("mass", mass, 0.0, 1e4, lo_open=True)
        self.rho = check_float("rho", rho, 0.0, 10.0)
        self.cda = check_float("cda", cda, 0.0, 100.0)
        self.omega_n = check_float("omega_n", omega_n, 0.0, 100.0, lo_open=True)
        self.zeta = check_float("zeta", zeta, 0.0, 10.0, lo_open=True)
        self.integral_ratio = check_float("integral_ratio", integral_ratio, 0.0, 10.0)
        self.a_max = check_float("a_max", a_max, 0.0, 1e3, lo_open=True)
        p = self.integral_ratio * self.omega_n
        self.kp = self.omega_n ** 2 + 2 * self.zeta * self.omega_n * p
        self.kd = 2 * self.zeta * self.omega_n + p
        self.ki = self.omega_n ** 2 * p
        shape = (self.n_envs, self.n_uavs, 3)
        self.targets = torch.zeros(shape, device=self.device, dtype=dtype)
        self.velocity = torch.zeros(shape, device=self.device, dtype=dtype)
        self.integral = torch.zeros(shape, device=self.device, dtype=dtype)
        self.pending_trim = torch.zeros(self.n_envs, dtype=torch.bool, device=self.device)

    def true_velocity(self, wind):
        """The controller's velocity state (m/s)."""
        return self.velocity

    def drag(self, v_rel: torch.Tensor) -> torch.Tensor:
        """Drag force (N) [B,N,3] for air velocity relative to the craft ``v_rel`` (m/s)."""
        return 0.5 * self.rho * self.cda * v_rel.norm(dim=-1, keepdim=True) * v_rel

    def reset(self, env_mask, positions):
        """Targets = ``positions``; zero velocity and integral state, for the masked envs."""
        m = self._mask(env_mask)[:, None, None]
        self.targets = torch.where(m, positions.to(self.dtype), self.targets)
        self.velocity = torch.where(m, torch.zeros_like(self.velocity), self.velocity)
        self.integral = torch.where(m, torch.zeros_like(self.integral), self.integral)
        self.pending_trim = self.pending_trim | m[:, 0, 0]

    def step(self, positions, wind, t, dt, generator):
        """Positions (m) after ``dt`` s of closed-loop flight, ``substeps`` semi-implicit Euler substeps."""
        h = float(dt) / self.substeps
        x, v, integ = positions, self.velocity, self.integral
        for k in range(self.substeps):
            w = wind(x, t + k * h, h, generator)
            x, v, integ = self._substep(x, v, integ, w, h, k)
        self.velocity, self.integral = v, integ
        return x

    def _substep(self, x, v, integ, w, h: float, k: int):
        """One semi-implicit Euler substep of ``h`` s in the wind ``w`` [B,N,3] (m/s): new (x, v, integral)."""
        lo, hi = self.z_range
        i_lim = self.a_max / self.ki if self.ki > 0 else 0.0
        if k == 0 and self.trim and self.ki > 0:
            trimmed = (-self.drag(w - v) / (self.mass * self.ki)).clamp(-i_lim, i_lim)
            integ = torch.where(self.pending_trim[:, None, None], trimmed, integ)
            self.pending_trim = torch.zeros_like(self.pending_trim)
        e = self.targets - x
        integ = (integ + h * e).clamp(-i_lim, i_lim) if self.ki > 0 else integ
        a_c = self.kp * e - self.kd * v + self.ki * integ
        n = a_c.norm(dim=-1, keepdim=True)
        a_c = a_c * torch.clamp(self.a_max / n.clamp(min=1e-12), max=1.0)
        acc = self.drag(w - v) / self.mass + a_c
        v = v + h * acc
        x = x + h * v
        z = x[..., 2:]
        at_bound = (z < lo) | (z > hi)
        x = torch.cat([x[..., :2], z.clamp(lo, hi)], dim=-1)
        v = torch.cat([v[..., :2], torch.where(at_bound, torch.zeros_like(v[..., 2:]), v[..., 2:])], dim=-1)
        return x, v, integ


class MixedMotion(HoldMotion):
    """Half the swarms hold position, half drift: env b's k-th episode (k = 0, 1, ... counted per env
    since construction or the last seeded reset) drifts when b + k is odd, so a batch of envs reset
    together holds both regimes at every instant and each env alternates between them (one env, or envs
    reset one at a time, alternate per episode). Holding envs fly :class:`HoldMotion` (same parameters),
    drifting envs :class:`DriftMotion` (dx/dt = wind); the wind is evaluated once per substep for both.
    Meant for training a policy that must work under either motion model; ``drifting`` [B] says which env
    does what. The hold update is
    computed for the drifting envs too and discarded (their integral state is meaningless until their
    next hold episode, whose reset zeroes it); a drifting UAV at the altitude bound keeps the wind's
    vertical velocity, as under ``drift``.
    """

    name = "mixed"

    def __init__(self, n_envs, n_uavs, **kw):
        super().__init__(n_envs, n_uavs, **kw)
        self.episodes = torch.zeros(self.n_envs, dtype=torch.long, device=self.device)  #: [B] episodes started per env
        self.drifting = torch.zeros(self.n_envs, dtype=torch.bool, device=self.device)  #: [B] this episode drifts

    def reseed(self):
        """Count episodes from 0 again (the regimes of a seeded reset do not depend on earlier episodes)."""
        self.episodes = torch.zeros_like(self.episodes)

    def true_velocity(self, wind):
        """The wind where drifting, the controller's velocity state where holding (m/s)."""
        return torch.where(self.drifting[:, None, None], wind, self.velocity)

    def reset(self, env_mask, positions):
        """As :meth:`HoldMotion.reset`; the masked envs also pick their regime for the new episode."""
        super().reset(env_mask, positions)
        m = self._mask(env_mask)
        index = torch.arange(self.n_envs, device=self.device)
        self.drifting = torch.where(m, (index + self.episodes) % 2 == 1, self.drifting)
        self.episodes = self.episodes + m.long()

    def step(self, positions, wind, t, dt, generator):
        """Positions (m) after ``dt`` s: the hold substep where holding, x += h * wind where drifting; a
        drifting UAV's velocity is the wind that carries it."""
        h = float(dt) / self.substeps
        drift = self.drifting[:, None, None]
        x, v, integ = positions, self.velocity, self.integral
        for k in range(self.substeps):
            w = wind(x, t + k * h, h, generator)
            xh, vh, integ = self._substep(x, v, integ, w, h, k)
            x, v = torch.where(drift, carried(x, w, h, self.z_range), xh), torch.where(drift, w, vh)
        self.velocity, self.integral = v, integ
        return x


MOTION_MODELS = {"drift": DriftMotion, "hold": HoldMotion, "mixed": MixedMotion}


def make_motion(name: str, n_envs: int, n_uavs: int, *, device="cpu", dtype=torch.float32, **params) -> MotionModel:
    """Build motion model ``name`` ("drift", "hold" or "mixed"); unknown names raise ValueError."""
    if name not in MOTION_MODELS:
        raise ValueError(f"unknown motion model {name!r}; allowed: {sorted(MOTION_MODELS)}")
    return MOTION_MODELS[name](n_envs, n_uavs, device=device, dtype=dtype, **params)
