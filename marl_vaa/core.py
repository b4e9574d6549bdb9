"""The batched simulator core: B environments x N UAVs stepped at once on CPU or CUDA.

All faces (PettingZoo, Gymnasium, the training vector env) are thin layers over ``SwarmCore``; the
beam itself is measured by :mod:`marl_vaa.physics.beam`, the only implementation of the measurement.

Timing of one step (``beam_timing``, docs/model.md section 7): the weights chosen from the observation
at t are applied and held for dt seconds while the wind moves the UAVs; the next observation is taken
at t + dt. ``decision`` (the paper's MDP) scores the beam (D, M, reward) at the decision instant t;
``interval`` scores the mean of D_lin and M_lin over the hold, the trapezoid rule on the points
t + k dt / K (k = 0..K, K = ``beam_substeps``), the motion being integrated in K pieces of dt / K;
``end`` scores it at t + dt. Under moderate Dryden a holding UAV moves ~8 cm rms per 0.5 s step, i.e. ~1.2 rad rms of
phase at 0.1 m (docs/model.md, section 7), so what it observed at t says little about its phase at
t + dt: ``interval`` and ``end`` make prediction part of the task.
Tensors are shaped [B, N, ...].
"""

from __future__ import annotations

import copy
import warnings
from dataclasses import dataclass
from typing import Optional

import torch

from .config import EnvConfig, check_device, check_seed
from .estimation import DEFAULT_ACCEL_PSD, SwarmTracker, expected_phasor
from .motion import deploy_swarm, make_motion, separation_violations
from .physics import mainlobe_radius, make_sampler, steering_phases
from .physics.array import hold_phase_errors, hold_phasor, rotate_phasor, wavenumber
from .physics.beam import D_FLOOR, Beam, BeamMeter, BeamTerms, bs_direction, hold_mean, oracle_weights, sidelobe_points
from .physics.consensus import average_consensus, comm_graph, is_connected, metropolis_weights
from .physics.noise import gauss_markov_step
from .wind import make_wind

#: per-UAV features of the local observation, before the optional ones and the shared wind estimate
LOCAL_FEATURES = ("dx", "dy", "dz", "altitude", "weight", "cos_delta", "sin_delta")
VELOCITY_FEATURES = ("vx", "vy", "vz")  #: with observe_velocity: the UAV's own velocity estimate (m/s)
PHASOR_FEATURES = ("cos_psi", "sin_psi", "phasor_magnitude")  #: with shared="phasor"
FILTER_FEATURES = ("kf_re", "kf_im")  #: with observe_filter: the filtered expected phasor over the hold
#: with phase_frame="both": the phase columns (and with observe_filter the filter's) rotated by -psi_hat_i as well
ROTATED_FEATURES = ("cos_delta_psi", "sin_delta_psi")
ROTATED_FILTER_FEATURES = ("kf_re_psi", "kf_im_psi")
WIND_FEATURES = ("wind_speed", "cos_wind_dir", "sin_wind_dir")
PAPER_FEATURES = ("x", "y", "z", "weight")
#: frames of the recorded hold phasor with shared: phasor (``SwarmCore.hold_phasor_frame``)
HOLD_PHASOR_FRAMES = ("swarm", "estimate")
__all__ = ["SwarmCore", "BeamMetrics", "beam_reward", "D_FLOOR", "HOLD_PHASOR_FRAMES", "LOCAL_FEATURES",
           "VELOCITY_FEATURES", "PHASOR_FEATURES", "FILTER_FEATURES", "ROTATED_FEATURES", "ROTATED_FILTER_FEATURES",
           "WIND_FEATURES", "PAPER_FEATURES"]


@dataclass
class BeamMetrics:
    """Beam quality of every env after a step (all tensors [B]).

    D, M, static and oracle values are what the step scores (``beam_timing``): the decision instant, the
    hold-interval mean or the end of the hold; ``D_decision_dB`` / ``M_decision_dB`` are always the
    values at the decision instant (equal to ``D_dB`` / ``M_dB`` for ``decision`` timing).
    """

    D_lin: torch.Tensor
    M_lin: torch.Tensor
    D_dB: torch.Tensor
    M_dB: torch.Tensor
    static_D_dB: torch.Tensor
    oracle_D_dB: torch.Tensor
    separation_violations: torch.Tensor
    penalty: torch.Tensor
    D_decision_dB: torch.Tensor
    M_decision_dB: torch.Tensor


def beam_reward(cfg: EnvConfig, D_lin: torch.Tensor, M_lin: torch.Tensor) -> torch.Tensor:
    """The configured reward before the action penalty, [B], from linear D and M: ``ratio`` D_lin / M_lin**w or
    ``db`` D_dB - w M_dB, w = ``cfg.sidelobe_weight`` (1: the paper's D / M; 0: D alone)."""
    w = cfg.sidelobe_weight
    if cfg.reward == "ratio":
        return D_lin / (M_lin if w == 1.0 else M_lin ** w)
    d_db, m_db = 10 * torch.log10(D_lin), 10 * torch.log10(M_lin)
    return d_db - (m_db if w == 1.0 else w * m_db)


class SwarmCore:
    """Batched swarm simulator. ``reset`` then ``step(weights)``; observations via ``observe``.

    Args:
        config: validated :class:`EnvConfig`.
        n_envs: number of environments B.
        seed: seed of the core's random generator (None: nondeterministic).
        device: overrides ``config.device``.
    """

    def __init__(self, config: EnvConfig, n_envs: int = 1, seed: Optional[int] = None, device=None):
        if int(n_envs) < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs!r}")
        self.config = cfg = config
        self.B, self.N = int(n_envs), cfg.n_uavs
        check_device(device if device is not None else cfg.device, available=True)
        check_seed(seed)
        self.device = torch.device(device if device is not None else cfg.device)
        self.dtype = getattr(torch, cfg.dtype)
        self.k = wavenumber(cfg.wavelength)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(int(seed) if seed is not None else int(torch.randint(0, 2**62, (1,)).item()))
        kw = dict(device=self.device, dtype=self.dtype)
        self.bs = torch.tensor(cfg.bs_position, **kw)
        self.wind = make_wind(cfg.wind, self.B, self.N, speed=cfg.wind_speed, direction=cfg.wind_direction,
                              **kw, **cfg.wind_params)
        self.motion = make_motion(cfg.motion, self.B, self.N, z_range=cfg.z_range, **kw, **cfg.motion_params)
        if cfg.beam_timing != "decision":
            # the hold is flown in K pieces: integrate each with ceil(substeps / K) motion substeps, so the
            # integration is at least as fine as with decision timing and the wind is not evaluated K times more
            self.motion.substeps = -(-self.motion.substeps // cfg.beam_substeps)
        self.sampler = make_sampler(cfg.sampler, **cfg.sampler_params)
        self.directions = self.sampler.directions(self.device, self.dtype)  # [P, 3]
        self.meter = BeamMeter(self.directions, bool(getattr(self.sampler, "antipodal", False)), cfg.wavelength,
                               self.bs, cfg.directivity_domain, cfg.sidelobe_kernel)
        z = lambda *s: torch.zeros(*s, **kw)
        self.positions = z(self.B, self.N, 3)
        self.velocities = z(self.B, self.N, 3)  # true velocity (m/s) at the current instant
        self.init_positions = z(self.B, self.N, 3)
        self.estimates = z(self.B, self.N, 3)  # the position estimates the UAVs act on (m)
        self._velocity_estimates = z(self.B, self.N, 3)  # the velocity estimates the UAVs act on (m/s)
        self.wind_estimate = z(self.B, 2)  # shared (speed m/s, direction rad) the UAVs act on
        self.position_bias = z(self.B, self.N, 3)  # Gauss-Markov bias of the position estimates (m)
        self.wind_bias = z(self.B, 2)  # Gauss-Markov bias of the shared wind estimate (m/s, rad)
        self._history: list = []  # the last obs_delay_steps + 1 estimate snapshots, oldest first
        self.phases = z(self.B, self.N)
        self.weights = z(self.B, self.N)
        self.agent_rewards = z(self.B, self.N)  # each UAV's reward of the last step (``agent_reward``)
        self.init_weights = z(self.B, self.N)
        self.init_centroid = z(self.B, 3)
        self.mainlobe = z(self.B, 16 if cfg.mainlobe is None else 1)
        self.t = z(self.B)
        self.last_wind = z(self.B, self.N, 3)
        self.steps = torch.zeros(self.B, dtype=torch.long, device=self.device)
        self.metrics: Optional[BeamMetrics] = None
        self._warned_disconnected = False
        self._sidelobe_terms = None  # the SidelobeTerms of the current positions, if the last step computed it
        #: set True by a trainer that learns each UAV's true phasor over the hold as an auxiliary target: each step
        #: then records it in ``hold_phasor`` [B, N, 2] (Re, Im; with shared: phasor rotated into the frame
        #: ``hold_phasor_frame``: "swarm", by the swarm's true phase over the hold; "estimate", by each UAV's shared
        #: estimate psi_hat_i at the decision instant, the phase it observed)
        self.record_hold_phasor = False
        self.hold_phasor_frame = "swarm"
        self.hold_phasor: Optional[torch.Tensor] = None
        # observe_filter: each UAV's filters over its estimates, and the features they give (updated with them)
        self.tracker = SwarmTracker(*self.tracker_params()) if cfg.observe_filter else None
        self._filter_features = z(self.B, self.N, len(FILTER_FEATURES))

    def __getstate__(self) -> dict:
        """Picklable state (the generator is stored as its state): checkpoints hold the whole core."""
        d = dict(self.__dict__)
        d["generator"] = self.generator.get_state()
        d["_sidelobe_terms"] = None  # a cache (recomputed to the same numbers when needed)
        return d

    def __setstate__(self, d: dict) -> None:
        gen_state = d.pop("generator")
        self.__dict__.update(d)
        self.generator = torch.Generator(device=self.device)
        self.generator.set_state(gen_state)
        # a core pickled before the filter columns existed (an older checkpoint) has neither: it cannot observe them
        if "tracker" not in d:
            self.tracker = None
        if "_filter_features" not in d:
            self._filter_features = torch.zeros(self.B, self.N, len(FILTER_FEATURES), device=self.device,
                                                dtype=self.dtype)
        # nor one pickled before the hold phasor could be recorded (a trainer that records it sets these again)
        for k, v in (("record_hold_phasor", False), ("hold_phasor", None), ("hold_phasor_frame", "swarm")):
            self.__dict__.setdefault(k, v)

    # ------------------------------------------------------------------ geometry helpers
    def set_sidelobe_weight(self, w: float) -> None:
        """Set M's weight w in :func:`beam_reward` (``EnvConfig.sidelobe_weight``, >= 0) from the next step on;
        ValueError for a bad value."""
        if float(w) != self.config.sidelobe_weight:
            self.config = self.config.replace(sidelobe_weight=float(w))

    def bs_direction(self, positions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Centroid [B, 3] (m) and unit direction [B, 3] from it to the base station."""
        return bs_direction(positions, self.bs)

    def phase_offsets(self, positions: torch.Tensor) -> torch.Tensor:
        """delta_i (rad) [B, N]: each UAV's field phase at the BS relative to the swarm's phase centre
        (the centroid of ``positions``)."""
        c, u0 = self.bs_direction(positions)
        return self.phases + self.k * torch.einsum("bnc,bc->bn", positions - c.unsqueeze(1), u0)

    # ------------------------------------------------------------------ oracle and beam scores
    def oracle_weights(self) -> torch.Tensor:
        """Amplitude-oracle weights [B, N] at the current (true) positions: the D optimum of the instant."""
        return oracle_weights(self.positions, self.phases, self.bs, self.config.wavelength)[0]

    def oracle_D_dB(self) -> torch.Tensor:
        """Amplitude-oracle directivity (dB) [B] at the current positions (the decision instant)."""
        _, d = oracle_weights(self.positions, self.phases, self.bs, self.config.wavelength)
        return 10 * torch.log10(d.clamp_min(D_FLOOR))

    def instant_beam(self, weights: torch.Tensor) -> Beam:
        """Linear D and M [B] of ``weights`` [B, N] at the current true positions (the decision instant),
        measured as the step measures them."""
        beam, _ = self.meter.measure(self.positions, self.phases, weights, self.mainlobe, terms=self._sidelobe_terms)
        return beam

    def beam_terms(self) -> BeamTerms:
        """Differentiable ln D and ln M of weights at the current true positions (for the gradient oracle)."""
        return BeamTerms(self.meter, self.positions, self.phases, self.mainlobe)

    def score_hold(self, weights: torch.Tensor, path: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Linear (D, M) [B] the coming step would score for ``weights`` [B, N] if the UAVs flew ``path``
        [B, K, N, 3] (m, e.g. :meth:`peek_hold_positions`): decision timing: at the current positions (``path``
        unused); interval: the hold mean over the current positions and ``path``; end: at ``path[:, -1]``."""
        cfg = self.config
        if cfg.beam_timing == "decision":
            beam = self.instant_beam(weights)
            return beam.D_lin, beam.M_lin
        if cfg.beam_timing == "end":
            return self.meter.score_hold(path[:, -1:], self.phases, weights, self.mainlobe, None)
        full = torch.cat([self.positions.unsqueeze(1), path], 1)
        return self.meter.score_hold(full, self.phases, weights, self.mainlobe, cfg.sidelobe_substeps)

    def hold_offsets(self) -> torch.Tensor:
        """Times (s) after the decision instant of the points where the coming step scores the beam:
        [0] for decision timing, dt k / K (k = 0..K, trapezoid weights) for interval, [dt] for end."""
        cfg = self.config
        kw = dict(device=self.device, dtype=self.dtype)
        if cfg.beam_timing == "decision":
            return torch.zeros(1, **kw)
        if cfg.beam_timing == "end":
            return torch.full((1,), float(cfg.dt), **kw)
        K = cfg.beam_substeps
        return torch.arange(0, K + 1, **kw) * (cfg.dt / K)

    def hold_horizons(self) -> torch.Tensor:
        """Seconds [K] from the instant of the estimates the UAVs act on to each point where the coming step
        scores the beam: :meth:`hold_offsets` plus the observation delay."""
        return self.hold_offsets() + self.config.obs_delay_steps * self.config.dt

    def hold_point_weights(self) -> torch.Tensor:
        """Weights [K] (sum 1, float64) of those points in the step's score: the trapezoid rule over the K + 1
        points of ``beam_timing: interval`` (physics.beam.hold_mean), 1 for a single point."""
        n = self.hold_offsets().shape[0]
        a = torch.ones(n, device=self.device, dtype=torch.float64)
        if n > 1:
            a[0] = a[-1] = 0.5
        return a / a.sum()

    def tracker_params(self, q: Optional[float] = None) -> tuple[float, float, float, float, float]:
        """(q, sigma_w, sigma_v, sigma_b, dt): the :class:`~marl_vaa.estimation.SwarmTracker` of this receiver
        (noise from the config: m, m/s, m; dt in s); ``q`` (m^2/s^3) None: the motion model's
        DEFAULT_ACCEL_PSD (0.05 for a model it does not list)."""
        cfg = self.config
        q = DEFAULT_ACCEL_PSD.get(cfg.motion, 0.05) if q is None else float(q)
        return (q, float(cfg.position_noise), float(cfg.velocity_noise), float(cfg.position_bias_sigma),
                float(cfg.dt))

    def _track(self, mask: Optional[torch.Tensor]) -> None:
        """observe_filter: advance each UAV's filters with the estimates just pushed (``mask`` [B] bool: start
        those envs' filters instead, the others unchanged; None: a step of every env) and recompute the
        filter features (:meth:`filter_features`)."""
        if self.tracker is None:
            return
        if mask is None:
            self.tracker.update(self.estimates, self._velocity_estimates)
        else:
            self.tracker.start(self.estimates, self._velocity_estimates, mask)
        mu, var = self.tracker.phase_moments(self.phases, self.bs, self.config.wavelength, self.hold_horizons())
        self._filter_features = expected_phasor(mu, var, self.hold_point_weights()).to(self.dtype)

    def filter_features(self) -> torch.Tensor:
        """[B, N, 2] (linear): sum_k a_k E[exp(j delta_i(tau_k))], each UAV's expected phasor of its own phase
        error at the points where the coming step scores the beam, from its constant-velocity Kalman filters
        over its own estimates and the shared phase centre (docs/model.md, "Filtered phase"); ``kalman_rule``
        is max(0, real part). Zeros unless ``observe_filter``."""
        return self._filter_features

    def peek_hold_positions(self) -> torch.Tensor:
        """True positions (m) [B, K, N, 3] at the hold's sub-step points t + k dt / K (k = 1..K) of the coming
        step, WITHOUT advancing the core (the step then flies exactly these positions). For decision timing
        the hold is flown in one piece: K = 1, the positions at t + dt."""
        gen = torch.Generator(device=self.device)
        gen.set_state(self.generator.get_state())
        wind, motion = copy.deepcopy(self.wind), copy.deepcopy(self.motion)
        path, _ = self._fly_hold(wind, motion, gen)
        return path

    # ------------------------------------------------------------------ reset
    def reset(self, env_mask: Optional[torch.Tensor] = None, seed: Optional[int] = None) -> None:
        """Start new episodes for the envs in ``env_mask`` (all if None); ``seed`` reseeds the core."""
        check_seed(seed)
        if seed is not None:
            self.generator.manual_seed(int(seed))
            self.motion.reseed()
        cfg = self.config
        mask = torch.ones(self.B, dtype=torch.bool, device=self.device) if env_mask is None else env_mask.to(self.device)
        n = int(mask.sum().item())
        if n == 0:
            return
        idx = mask.nonzero().squeeze(-1)
        pos = deploy_swarm(n, self.N, x_range=cfg.x_range, y_range=cfg.y_range, z_range=cfg.z_range, d_min=cfg.d_min,
                           generator=self.generator, device=self.device, dtype=self.dtype)
        c, u0 = self.bs_direction(pos)
        phases = steering_phases(pos, u0, cfg.wavelength, reference=c)
        w0, _ = oracle_weights(pos, phases, self.bs, cfg.wavelength)  # the optimum at t = 0
        a0 = torch.polar(w0, phases)
        if cfg.mainlobe is None:
            radii = mainlobe_radius(pos - c.unsqueeze(1), a0, u0, cfg.wavelength)
        else:
            radii = torch.full((n, 1), float(cfg.mainlobe), device=self.device, dtype=self.dtype)
        self._sidelobe_terms = None  # the positions (and phases) change
        self.positions[idx] = pos
        self.init_positions[idx] = pos
        self.init_centroid[idx] = c
        self.phases[idx] = phases
        self.weights[idx] = w0
        self.init_weights[idx] = w0
        self.mainlobe[idx] = radii.to(self.dtype)
        self.t[idx] = 0.0
        self.steps[idx] = 0
        self.wind.reset(mask, self.positions, self.generator)
        self.motion.reset(mask, self.positions)
        now = self.wind(self.positions, self.t, 0.0, self.generator)  # dt = 0: does not advance the wind
        self.last_wind = torch.where(mask[:, None, None], now, self.last_wind)
        self._update_velocities()
        self._reset_biases(mask)
        self._push_estimates(self._draw_estimates(advance=False), mask)
        self._track(mask)
        m, _ = self._measure_instant(self.positions, self.weights, self.action_penalty(None))
        self.metrics = m if self.metrics is None else _merge_metrics(self.metrics, m, mask)

    # ------------------------------------------------------------------ step
    def actions_to_weights(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw actions [B, N] -> (weights in [0, 1], penalty p0 [B]). Discrete: level k -> k/(K-1)."""
        if self.config.action_mode == "discrete":
            k = actions.to(self.dtype)
            w = k.clamp(0, self.config.n_levels - 1) / (self.config.n_levels - 1)
            raw = k / (self.config.n_levels - 1)
        else:
            raw = actions.to(self.dtype)
            w = raw.clamp(0.0, 1.0)
        return w, self.action_penalty(raw)

    def action_penalty(self, raw: Optional[torch.Tensor]) -> torch.Tensor:
        """p0 [B] = action_penalty * mean over UAVs of the distance of raw actions outside [0, 1]
        (zeros for ``raw=None``: weights already in [0, 1])."""
        if raw is None:
            return torch.zeros(self.B, device=self.device, dtype=self.dtype)
        return self.config.action_penalty * (raw - raw.clamp(0.0, 1.0)).abs().mean(-1)

    def step(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Apply and hold the weights for dt seconds, score the beam (``beam_timing``) and observe at t + dt.
        Returns (reward [B], truncated [B] bool).

        ``actions`` [B, N]: weights (continuous) or level indices (discrete). Non-finite values
        or a wrong shape raise ValueError. Metrics of the step are in ``self.metrics``.
        """
        actions = torch.as_tensor(actions, device=self.device)
        if actions.shape != (self.B, self.N):
            raise ValueError(f"actions must have shape ({self.B}, {self.N}) = (envs, UAVs), got {tuple(actions.shape)}")
        if actions.is_floating_point() and not bool(torch.isfinite(actions).all()):
            bad = (~torch.isfinite(actions)).nonzero()[0].tolist()
            raise ValueError(f"non-finite action for env {bad[0]}, UAV {bad[1]} (uav_{bad[1]}); actions must be finite")
        weights, penalty = self.actions_to_weights(actions)
        self.weights = weights
        psi_hat = self._observed_shared_phase() if self.record_hold_phasor else None
        timing = self.config.beam_timing
        m, at_t = self._measure_instant(self.positions, self.weights, penalty, want_oracle=timing != "decision")
        start = self.positions
        path, self.last_wind = self._fly_hold(self.wind, self.motion, self.generator)
        self.positions, self._sidelobe_terms = path[:, -1], None
        if timing != "decision":
            m = self._measure_hold(path, m, at_t)
        self.metrics = m
        self.t = self.t + self.config.dt
        self.steps = self.steps + 1
        self._update_velocities()
        self._push_estimates(self._draw_estimates(advance=True), None)
        self._track(None)
        reward = beam_reward(self.config, m.D_lin, m.M_lin) - penalty
        self.agent_rewards = self._agent_rewards(reward, start, path)
        if self.record_hold_phasor:
            delta = hold_phase_errors(self._scoring_points(start, path), self.phases, self.bs, self.config.wavelength)
            z = hold_phasor(delta, self.hold_point_weights(), rotate=psi_hat is None and self.config.shared == "phasor")
            self.hold_phasor = z if psi_hat is None else rotate_phasor(z, psi_hat.to(z.dtype))
        truncated = self.steps >= self.config.max_cycles
        return reward, truncated

    def _observed_shared_phase(self) -> Optional[torch.Tensor]:
        """psi_hat_i [B, N] rad, the phase of each UAV's shared estimate of the swarm's mean phasor as it observes
        it now, where the recorded hold phasor is to be rotated by it (``hold_phasor_frame: estimate`` with
        shared: phasor); otherwise None."""
        if self.hold_phasor_frame not in HOLD_PHASOR_FRAMES:
            raise ValueError(f"unknown hold_phasor_frame {self.hold_phasor_frame!r}; allowed: "
                             f"{', '.join(HOLD_PHASOR_FRAMES)}")
        if self.hold_phasor_frame != "estimate" or self.config.shared != "phasor":
            return None
        return self.shared_phase()

    def _agent_rewards(self, reward: torch.Tensor, start: torch.Tensor, path: torch.Tensor) -> torch.Tensor:
        """Each UAV's reward [B, N] of the step just scored: ``shared``: the swarm's ``reward`` [B];
        ``difference``: ``reward`` minus D_dB of the held weights with that UAV's weight set to 0, scored like
        D (``beam_timing``) over the positions ``start`` [B, N, 3] at t and ``path`` [B, K, N, 3] of the hold
        (m). The subtracted term does not depend on the UAV's own action, so it is a baseline: each UAV's
        policy gradient keeps its mean and loses the other UAVs' share of its variance (docs/model.md)."""
        cfg = self.config
        if cfg.agent_reward == "shared":
            return reward.unsqueeze(-1).expand(self.B, self.N)
        points = self._scoring_points(start, path)
        d_out = hold_mean(self.meter.hold_leave_one_out(points, self.phases, self.weights).transpose(1, 2))
        return reward.unsqueeze(-1) - 10 * torch.log10(d_out)

    def _scoring_points(self, start: torch.Tensor, path: torch.Tensor) -> torch.Tensor:
        """True positions (m) [B, K, N, 3] where the step just taken scored the beam (``beam_timing``): the
        decision instant ``start`` [B, N, 3], the end of the hold, or the instant and the hold ``path`` [B, K, N, 3]."""
        timing = self.config.beam_timing
        if timing == "decision":
            return start.unsqueeze(1)
        return path[:, -1:] if timing == "end" else torch.cat([start.unsqueeze(1), path], 1)

    def _fly_hold(self, wind, motion, generator) -> tuple[torch.Tensor, torch.Tensor]:
        """Fly the hold interval from the current state with the given wind, motion and generator:
        (positions [B, K, N, 3] at t + k dt / K, k = 1..K (K = 1 for decision timing), last wind felt)."""
        cfg = self.config
        K = 1 if cfg.beam_timing == "decision" else cfg.beam_substeps
        h = cfg.dt / K
        felt = [self.last_wind]

        def record(positions, t, dt, gen):  # the wind model, remembering the last velocity the UAVs felt
            felt[0] = wind(positions, t, dt, gen)
            return felt[0]

        x, points = self.positions, []
        for k in range(K):
            x = motion.step(x, record, self.t + k * h, h, generator)
            points.append(x)
        return torch.stack(points, 1), felt[0]

    # ------------------------------------------------------------------ measurement
    def measure(self, positions: torch.Tensor, weights: torch.Tensor, penalty: torch.Tensor) -> BeamMetrics:
        """Beam metrics [B] for ``weights`` [B, N] at the instant ``positions`` [B, N, 3] (m), with the
        calibrated phases (the decision-timing step metric)."""
        return self._measure_instant(positions, weights, penalty)[0]

    def _measure_instant(self, positions, weights, penalty, want_oracle: bool = False):
        """(BeamMetrics at one instant, (linear static D [B], oracle weights [B, N] or None, their linear D [B]
        or None) if ``want_oracle`` else None; the oracle only with info_oracle)."""
        cfg = self.config
        terms = self._sidelobe_terms if positions is self.positions else None
        beam, d_static = self.meter.measure(positions, self.phases, weights, self.mainlobe, self.init_weights, terms)
        oracle_w = None
        if cfg.info_oracle:
            oracle_w, d_or = oracle_weights(positions, self.phases, self.bs, cfg.wavelength)
            oracle_db = 10 * torch.log10(d_or.clamp_min(D_FLOOR))
        else:
            oracle_db = torch.full_like(beam.D_lin, float("nan"))
            d_or = None
        d_db, m_db = 10 * torch.log10(beam.D_lin), 10 * torch.log10(beam.M_lin)
        d_static = d_static.clamp_min(D_FLOOR)
        metrics = BeamMetrics(
            D_lin=beam.D_lin, M_lin=beam.M_lin, D_dB=d_db, M_dB=m_db,
            static_D_dB=10 * torch.log10(d_static), oracle_D_dB=oracle_db,
            separation_violations=separation_violations(positions, cfg.d_min), penalty=penalty,
            D_decision_dB=d_db, M_decision_dB=m_db)
        if not want_oracle:
            return metrics, None
        return metrics, (d_static, oracle_w, None if d_or is None else d_or.clamp_min(D_FLOOR))

    def _measure_hold(self, path: torch.Tensor, instant: BeamMetrics, at_t: tuple) -> BeamMetrics:
        """Metrics of the held weights scored over the hold: interval timing (``path`` [B, K, N, 3], the
        sub-step points): the trapezoid mean over the decision instant (values from ``instant``) and the K
        points, M at ``sidelobe_substeps`` of them; end timing (``path`` [B, 1, N, 3]): at the end.
        Decision-instant values, separation and penalty from ``instant``; ``at_t``: (static D, oracle weights,
        oracle D) at the decision instant (linear; the oracle ones None without info_oracle)."""
        cfg = self.config
        d_static, oracle_w, d_oracle = at_t
        oracle = oracle_w is not None
        extra = [self.init_weights] + ([oracle_w] if oracle else [])
        # M at the end of the hold: its weight-independent part is kept for the next decision instant, where the
        # UAVs are at the same positions (self._sidelobe_terms, valid until the positions change)
        m_end, self._sidelobe_terms = self.meter.hold_sidelobes(path[:, -1:], self.phases, self.weights,
                                                                self.mainlobe, keep_terms=True)
        if cfg.beam_timing == "end":
            d_all = [d[:, 0] for d in self.meter.hold_directivity(path[:, -1:], self.phases, self.weights, *extra)]
            m_lin = m_end[:, 0]
        else:
            K = path.shape[1]
            d_sub = self.meter.hold_directivity(path, self.phases, self.weights, *extra)  # each [B, K]
            d0 = [instant.D_lin, d_static] + ([d_oracle] if oracle else [])
            d_all = [hold_mean(torch.cat([a.unsqueeze(1), d], 1)) for a, d in zip(d0, d_sub)]
            idx = sidelobe_points(K, K if cfg.sidelobe_substeps is None else cfg.sidelobe_substeps)
            inner = [i - 1 for i in idx[1:-1]]
            m_sub = [self.meter.hold_sidelobes(path[:, inner], self.phases, self.weights, self.mainlobe)] if inner else []
            m_lin = hold_mean(torch.cat([instant.M_lin.unsqueeze(1)] + m_sub + [m_end], 1))
        d_lin = d_all[0]
        oracle_db = 10 * torch.log10(d_all[2]) if oracle else torch.full_like(d_lin, float("nan"))
        return BeamMetrics(
            D_lin=d_lin, M_lin=m_lin, D_dB=10 * torch.log10(d_lin), M_dB=10 * torch.log10(m_lin),
            static_D_dB=10 * torch.log10(d_all[1]), oracle_D_dB=oracle_db,
            separation_violations=instant.separation_violations, penalty=instant.penalty,
            D_decision_dB=instant.D_dB, M_decision_dB=instant.M_dB)

    # ------------------------------------------------------------------ estimates
    def _update_velocities(self) -> None:
        """True velocities (m/s) [B, N, 3]: the motion's state (hold) or the wind that carries the UAVs (drift)."""
        self.velocities = self.motion.true_velocity(self.last_wind).clone()

    def _reset_biases(self, mask: torch.Tensor) -> None:
        """Draw the estimate biases of the masked envs from their stationary distribution (only where enabled)."""
        cfg, g = self.config, self.generator
        if cfg.position_bias_sigma > 0:
            b = cfg.position_bias_sigma * torch.randn(self.position_bias.shape, generator=g, device=self.device,
                                                      dtype=self.dtype)
            self.position_bias = torch.where(mask[:, None, None], b, self.position_bias)
        sig = torch.tensor([cfg.wind_speed_bias_sigma, cfg.wind_direction_bias_sigma], device=self.device,
                           dtype=self.dtype)
        if bool((sig > 0).any()):
            b = sig * torch.randn(self.wind_bias.shape, generator=g, device=self.device, dtype=self.dtype)
            self.wind_bias = torch.where(mask[:, None], b, self.wind_bias)

    def _draw_estimates(self, advance: bool) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Draw this instant's noisy estimates (position [B, N, 3], velocity [B, N, 3], wind [B, 2]); with
        ``advance`` the Gauss-Markov biases first move on by dt. Noise draws happen only for enabled terms,
        so the random stream of a configuration without them is unchanged."""
        cfg = self.config
        g = self.generator
        noise = torch.randn(self.positions.shape, generator=g, device=self.device, dtype=self.dtype)
        pos_est = self.positions + cfg.position_noise * noise
        wind_mean = self.last_wind.mean(1)  # [B, 3]
        speed = wind_mean[:, :2].norm(dim=-1)
        direction = torch.atan2(wind_mean[:, 1], wind_mean[:, 0])
        n2 = torch.randn(2, self.B, generator=g, device=self.device, dtype=self.dtype)
        if cfg.position_bias_sigma > 0:
            if advance:
                self.position_bias = gauss_markov_step(self.position_bias, cfg.position_bias_sigma,
                                                       cfg.position_bias_tau, cfg.dt, g)
            pos_est = pos_est + self.position_bias
        vel_est = self.velocities
        if cfg.velocity_noise > 0:
            vel_est = vel_est + cfg.velocity_noise * torch.randn(vel_est.shape, generator=g, device=self.device,
                                                                 dtype=self.dtype)
        if cfg.wind_speed_bias_sigma > 0 or cfg.wind_direction_bias_sigma > 0:
            if advance:
                sig = torch.tensor([cfg.wind_speed_bias_sigma, cfg.wind_direction_bias_sigma], device=self.device,
                                   dtype=self.dtype)
                self.wind_bias = gauss_markov_step(self.wind_bias, sig, cfg.wind_bias_tau, cfg.dt, g)
            wind_est = torch.stack([(speed + cfg.wind_speed_noise * n2[0] + self.wind_bias[:, 0]).clamp_min(0.0),
                                    direction + cfg.wind_direction_noise * n2[1] + self.wind_bias[:, 1]], -1)
        else:
            wind_est = torch.stack([(speed + cfg.wind_speed_noise * n2[0]).clamp_min(0.0),
                                    direction + cfg.wind_direction_noise * n2[1]], -1)
        return pos_est, vel_est, wind_est

    def _push_estimates(self, fresh: tuple, reset_mask: Optional[torch.Tensor]) -> None:
        """Append a snapshot to the obs_delay_steps-long history (masked envs: fill it with ``fresh``) and set
        the estimates the UAVs act on to the oldest snapshot."""
        depth = self.config.obs_delay_steps + 1
        if reset_mask is None:
            self._history.append(fresh)
            del self._history[:-depth]
        else:
            if len(self._history) < depth:
                self._history = [fresh] * depth
            m3, m2 = reset_mask[:, None, None], reset_mask[:, None]
            masks = (m3, m3, m2)
            self._history = [tuple(torch.where(mk, f, h) for mk, f, h in zip(masks, fresh, snap))
                             for snap in self._history[:-1]] + [fresh]
        self.estimates, self._velocity_estimates, self.wind_estimate = self._history[0]

    # ------------------------------------------------------------------ what the UAVs know
    def position_estimates(self) -> torch.Tensor:
        """Position estimates (m) [B, N, 3] the UAVs act on (noisy, obs_delay_steps old)."""
        return self.estimates

    def velocity_estimates(self) -> torch.Tensor:
        """Velocity estimates (m/s) [B, N, 3] the UAVs act on (noisy, obs_delay_steps old)."""
        return self._velocity_estimates

    def phase_error_estimates(self) -> torch.Tensor:
        """delta_hat_i (rad, not wrapped) [B, N]: each UAV's phase error from its own position estimate,
        relative to the shared phase centre (the centroid of the estimates)."""
        return self.phase_offsets(self.estimates)

    def shared_phase(self) -> torch.Tensor:
        """psi_hat_i [B, N] rad: the phase of each UAV's shared estimate of the swarm's mean phasor
        (:meth:`shared_phasor`; the same in every row with ``consensus_rounds: null``)."""
        ph = self.shared_phasor()
        return torch.atan2(ph[..., 1], ph[..., 0])

    def shared_phasor(self) -> torch.Tensor:
        """[B, N, 3]: (cos psi_hat, sin psi_hat, |z_hat|) per UAV, z_hat its consensus estimate of the swarm's
        mean phasor (1/N) sum_i exp(j delta_hat_i) after ``consensus_rounds`` rounds over the communication
        graph of the true positions (``comm_range``); ``consensus_rounds=None``: the exact mean."""
        cfg = self.config
        delta = self.phase_error_estimates()
        z = torch.stack([torch.cos(delta), torch.sin(delta)], -1)  # [B, N, 2]
        if cfg.consensus_rounds is None:
            zbar = average_consensus(z, None, None)
        else:
            adj = comm_graph(self.positions, cfg.comm_range)
            if not self._warned_disconnected and cfg.consensus_rounds > 0:
                connected = is_connected(adj)
                if not bool(connected.all()):
                    self._warned_disconnected = True
                    bad = int((~connected).nonzero()[0, 0])
                    warnings.warn(f"the communication graph (comm_range {cfg.comm_range} m) is disconnected in env "
                                  f"{bad}: consensus converges to each component's own mean, not the swarm's; "
                                  f"raise comm_range or use consensus_rounds: null (exact mean)", RuntimeWarning,
                                  stacklevel=2)
            zbar = average_consensus(z, metropolis_weights(adj, self.dtype), cfg.consensus_rounds)
        mag = zbar.norm(dim=-1)
        safe = mag.clamp_min(1e-12)
        cos_psi = torch.where(mag > 0, zbar[..., 0] / safe, torch.ones_like(mag))
        sin_psi = torch.where(mag > 0, zbar[..., 1] / safe, torch.zeros_like(mag))
        return torch.stack([cos_psi, sin_psi, mag], -1)

    def observe(self) -> torch.Tensor:
        """Local observations [B, N, obs_dim] (decentralised execution: UAV i's row uses only its own
        estimates, the shared phase centre, the shared wind estimate and, with ``shared="phasor"``, its
        consensus estimate of the swarm's mean phasor). With ``displacement_frame="swarm"`` the displacement
        (m) and velocity (m/s) columns are taken relative to the swarm means (the shared phase centre's
        displacement and velocity), so a swarm carried away by the wind reads as one that stays. With
        ``phase_frame="shared"`` the UAV's own phase columns (cos / sin delta_hat_i, and kf_re / kf_im) are
        rotated by -psi_hat_i, the phase of its shared estimate of the swarm's mean phasor: read in the frame
        of the common rotation that leaves D unchanged; ``phase_frame="both"`` keeps them and appends the rotated
        ones (``cos_delta_psi``, ``sin_delta_psi``, ``kf_re_psi``, ``kf_im_psi``). Feature names:
        :meth:`feature_names`."""
        cfg = self.config
        shared = self.shared_phasor() if cfg.shared == "phasor" else None
        psi = torch.atan2(shared[..., 1], shared[..., 0]) if cfg.phase_frame != "centre" else None
        rotate = cfg.phase_frame == "shared"  # the phase columns themselves; "both": appended
        delta = self.phase_offsets(self.estimates) if cfg.observation == "local" or cfg.phase_frame == "both" else None
        ws, wd = self.wind_estimate[:, 0], self.wind_estimate[:, 1]
        wind = torch.stack([ws / 10.0, torch.cos(wd), torch.sin(wd)], -1).unsqueeze(1).expand(-1, self.N, -1)
        if cfg.observation == "paper":
            parts = [self.estimates, self.weights.unsqueeze(-1)]
        else:
            disp = self.estimates - self.init_positions
            if cfg.displacement_frame == "swarm":  # relative to the shared phase centre's own displacement
                disp = disp - disp.mean(1, keepdim=True)
            zmid = 0.5 * (cfg.z_range[0] + cfg.z_range[1])
            zhalf = 0.5 * (cfg.z_range[1] - cfg.z_range[0])
            alt = ((self.estimates[..., 2] - zmid) / zhalf).unsqueeze(-1)
            own = delta - psi if rotate else delta
            parts = [disp, alt, self.weights.unsqueeze(-1), torch.cos(own).unsqueeze(-1), torch.sin(own).unsqueeze(-1)]
        if cfg.observe_velocity:
            v = self._velocity_estimates
            parts.append(v - v.mean(1, keepdim=True) if cfg.displacement_frame == "swarm" else v)
        if cfg.observe_filter:
            parts.append(rotate_phasor(self._filter_features, psi) if rotate else self._filter_features)
        if shared is not None:
            parts.append(shared)
        if cfg.phase_frame == "both":
            parts += [torch.cos(delta - psi).unsqueeze(-1), torch.sin(delta - psi).unsqueeze(-1)]
            if cfg.observe_filter:
                parts.append(rotate_phasor(self._filter_features, psi))
        obs = torch.cat(parts + [wind], -1)
        if cfg.agent_id:
            eye = torch.eye(self.N, device=self.device, dtype=self.dtype).expand(self.B, -1, -1)
            obs = torch.cat([obs, eye], -1)
        return obs

    def feature_names(self) -> tuple[str, ...]:
        """Names of the columns of one UAV's local observation row (the agent id as ``id_0`` ...)."""
        cfg = self.config
        names = PAPER_FEATURES if cfg.observation == "paper" else LOCAL_FEATURES
        names += VELOCITY_FEATURES if cfg.observe_velocity else ()
        names += FILTER_FEATURES if cfg.observe_filter else ()
        names += PHASOR_FEATURES if cfg.shared == "phasor" else ()
        names += self._rotated_names()
        return names + WIND_FEATURES + (tuple(f"id_{i}" for i in range(self.N)) if cfg.agent_id else ())

    def _per_uav_dim(self) -> int:
        cfg = self.config
        base = len(PAPER_FEATURES) if cfg.observation == "paper" else len(LOCAL_FEATURES)
        return (base + (len(VELOCITY_FEATURES) if cfg.observe_velocity else 0)
                + (len(FILTER_FEATURES) if cfg.observe_filter else 0)
                + (len(PHASOR_FEATURES) if cfg.shared == "phasor" else 0) + len(self._rotated_names()))

    def _rotated_names(self) -> tuple[str, ...]:
        """The appended rotated columns of ``phase_frame="both"`` (none otherwise)."""
        if self.config.phase_frame != "both":
            return ()
        return ROTATED_FEATURES + (ROTATED_FILTER_FEATURES if self.config.observe_filter else ())

    @property
    def obs_dim(self) -> int:
        """Length of one UAV's local observation."""
        return self._per_uav_dim() + len(WIND_FEATURES) + (self.N if self.config.agent_id else 0)

    def state(self, obs: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Global state [B, state_dim]: every UAV's features (without id; with observe_velocity every UAV's
        velocity estimate), the wind estimate, the current D_dB/10 and M_dB/10, and the episode time
        fraction (for a centralised critic or agent). ``obs``: :meth:`observe` of this instant if the caller
        already has it (not recomputed)."""
        obs = self.observe() if obs is None else obs
        obs = obs[..., : self.obs_dim - (self.N if self.config.agent_id else 0)]
        n_wind = len(WIND_FEATURES)
        per_uav = obs[..., :-n_wind].reshape(self.B, -1)
        wind = obs[:, 0, -n_wind:]
        m = self.metrics
        extra = torch.stack([m.D_dB / 10.0, m.M_dB / 10.0, self.steps.to(self.dtype) / self.config.max_cycles], -1)
        return torch.cat([per_uav, wind, extra], -1)

    @property
    def state_dim(self) -> int:
        """Length of the global state vector."""
        return self.N * self._per_uav_dim() + len(WIND_FEATURES) + 3


def _merge_metrics(old: BeamMetrics, new: BeamMetrics, mask: torch.Tensor) -> BeamMetrics:
    out = {}
    for k in old.__dataclass_fields__:
        a, b = getattr(old, k), getattr(new, k)
        out[k] = torch.where(mask, b.to(a.dtype), a)
    return BeamMetrics(**out)
