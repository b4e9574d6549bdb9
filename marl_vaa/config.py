"""Typed environment configuration: a dataclass, YAML presets and keyword overrides.

``load_env_config(preset="paper-8", wind="dryden", wind_speed=8.0)`` starts from a preset
(``marl_vaa/presets/<name>.yaml``, also reachable as ``configs/presets/``), applies a YAML file
if given, then keyword overrides, and validates everything with errors that name the field and
the allowed values. ``cfg.replace(**changes)`` is a validated copy with changes.

The names a field accepts come from the registries beside what they name: wind models
(``wind.WIND_MODELS``), motion models (``motion.MOTION_MODELS``) and the simulator's samplers
(``physics.sidelobes.FIXED_SAMPLER_NAMES``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from .motion import MOTION_MODELS, PACKING_DENSITY, check_packable, make_motion
from .physics.fused import KERNEL_NAMES
from .physics.sidelobes import FIXED_SAMPLER_NAMES, make_sampler
from .resources import PRESETS, bundled_path, preset_path
from .wind import WIND_MODELS, check_wind
from .yaml_input import read_yaml_mapping

PRESET_DIR = bundled_path(PRESETS)

OBSERVATION_NAMES = ("local", "paper")
DISPLACEMENT_FRAMES = ("start", "swarm")
PHASE_FRAMES = ("centre", "shared", "both")
REWARD_NAMES = ("ratio", "db")
AGENT_REWARD_NAMES = ("shared", "difference")
ACTION_NAMES = ("continuous", "discrete")
DOMAIN_NAMES = ("sphere", "upper_hemisphere")
DTYPE_NAMES = ("float32", "float64")
BEAM_TIMING_NAMES = ("decision", "interval", "end")
SHARED_NAMES = ("centroid", "phasor")
#: action mode of every evaluation: all evaluation policies output weights in [0, 1]
EVALUATION_ACTION_MODE = "continuous"
#: largest swarm the simulator accepts; see ``EnvConfig.validate`` for the measured cost per step
MAX_UAVS = 1024


@dataclass
class EnvConfig:
    """Everything that defines a swarm scenario. Units: metres, seconds, radians, m/s."""

    n_uavs: int = 8  #: number of UAVs N (>= 2)
    wavelength: float = 0.1  #: carrier wavelength (m); 3 GHz
    x_range: tuple = (0.0, 50.0)  #: deployment airspace x extent (m)
    y_range: tuple = (0.0, 50.0)  #: deployment airspace y extent (m)
    z_range: tuple = (30.0, 50.0)  #: altitude bounds z_min, z_max (m), enforced during flight
    d_min: float = 0.5  #: minimum UAV separation at deployment (m)
    bs_position: tuple = (325.0, 25.0, 0.0)  #: ground base station (m)
    dt: float = 0.5  #: control period (s)
    max_cycles: int = 200  #: steps per episode (200 x 0.5 s = 100 s)
    wind: str = "constant"  #: wind model name
    wind_speed: float = 5.0  #: mean wind speed (m/s)
    wind_direction: float = 0.0  #: direction the wind blows toward, from +x toward +y (rad)
    wind_params: dict = field(default_factory=dict)  #: extra model parameters (e.g. intensity)
    motion: str = "hold"  #: "drift" (the paper), "hold" (position hold under drag) or "mixed" (half drift; training)
    motion_params: dict = field(default_factory=dict)  #: extra motion parameters
    observation: str = "local"  #: "local" (phase-error features) or "paper" (raw state)
    agent_id: bool = False  #: append a one-hot agent id to local observations
    position_noise: float = 0.0  #: std of each UAV's own position estimate (m)
    wind_speed_noise: float = 0.0  #: std of the shared wind speed estimate (m/s)
    wind_direction_noise: float = 0.0  #: std of the shared wind direction estimate (rad)
    reward: str = "ratio"  #: "ratio" = D_lin / M_lin**w - p0, "db" = D_dB - w M_dB - p0 (w = sidelobe_weight)
    sidelobe_weight: float = 1.0  #: w, the weight of M in the reward (0: D alone; 1: the paper's D / M)
    agent_reward: str = "shared"  #: each UAV's reward: "shared" (the swarm's r) or "difference" (r - D_dB without that UAV; reward db)
    action_penalty: float = 1.0  #: p0 = action_penalty * mean distance of raw actions outside [0, 1]
    action_mode: str = "continuous"  #: "continuous" Box(0, 1) or "discrete" Discrete(n_levels)
    n_levels: int = 11  #: weight levels of the discrete action mode, w = k / (n_levels - 1)
    sampler: str = "fibonacci"  #: training M sampler: "fibonacci" or "grid"
    sampler_params: dict = field(default_factory=lambda: {"n_points": 4096, "antipodal": True})
    mainlobe: Optional[float] = None  #: None = first-null region; a float = cone half-angle (rad)
    directivity_domain: str = "sphere"  #: "sphere" (exact) or "upper_hemisphere" (paper artefact)
    info_oracle: bool = True  #: compute the amplitude oracle's D every step (for info and metrics)
    # when the beam is scored, estimation noise and swarm sharing (docs/model.md, section 7)
    beam_timing: str = "decision"  #: "decision" (at t), "interval" (mean over the hold t..t+dt), "end" (at t+dt)
    beam_substeps: int = 5  #: K sub-steps of the hold: points t + k dt / K, k = 0..K (interval / end timing only)
    sidelobe_substeps: Optional[int] = None  #: M at t and at this many of the K sub-steps (null: all K)
    obs_delay_steps: int = 0  #: the observation a UAV acts on is this many steps old
    observe_velocity: bool = False  #: add the UAV's own velocity estimate (m/s) to its local observation
    observe_filter: bool = False  #: add the UAV's Kalman-filtered expected phasor over the hold (kalman_rule's input)
    displacement_frame: str = "start"  #: "start": dx (m) from the start, v (m/s) as estimated; "swarm": both minus the swarm mean
    phase_frame: str = "centre"  #: "centre": the UAV's own phase columns as measured from the phase centre; "shared": rotated by -psi_hat_i; "both": the centre columns and the rotated ones (shared / both need shared: phasor)
    velocity_noise: float = 0.0  #: std of each UAV's own velocity estimate, white (m/s)
    position_bias_sigma: float = 0.0  #: std of each UAV's Gauss-Markov position-estimate bias (m)
    position_bias_tau: float = 30.0  #: correlation time of that bias (s)
    wind_speed_bias_sigma: float = 0.0  #: std of the Gauss-Markov bias of the shared wind speed estimate (m/s)
    wind_direction_bias_sigma: float = 0.0  #: std of the Gauss-Markov bias of the wind direction estimate (rad)
    wind_bias_tau: float = 60.0  #: correlation time of the wind-estimate biases (s)
    shared: str = "centroid"  #: "centroid" (shared phase centre) or "phasor" (plus the swarm's mean phasor)
    consensus_rounds: Optional[int] = None  #: rounds of average consensus for the phasor (null: exact mean)
    comm_range: float = 100.0  #: UAVs closer than this are neighbours of the consensus graph (m)
    device: str = "cpu"  #: torch device of the simulator core
    dtype: str = "float32"  #: simulator precision
    sidelobe_kernel: str = "eager"  #: M's sidelobe search: "eager" (torch ops) or "compiled" (one fused torch.compile kernel; same M to float rounding)

    def validate(self) -> "EnvConfig":
        """Raise ValueError naming the first bad field and the allowed range; return self."""
        _choice("wind", self.wind, sorted(WIND_MODELS))
        _choice("motion", self.motion, tuple(MOTION_MODELS))
        _choice("observation", self.observation, OBSERVATION_NAMES)
        _choice("displacement_frame", self.displacement_frame, DISPLACEMENT_FRAMES)
        _choice("phase_frame", self.phase_frame, PHASE_FRAMES)
        _choice("reward", self.reward, REWARD_NAMES)
        _choice("agent_reward", self.agent_reward, AGENT_REWARD_NAMES)
        if self.agent_reward == "difference" and self.reward != "db":
            raise ValueError(f"agent_reward: difference needs reward: db (it subtracts a D in dB), got reward: "
                             f"{self.reward}; allowed: reward db, or agent_reward shared")
        _choice("action_mode", self.action_mode, ACTION_NAMES)
        _choice("directivity_domain", self.directivity_domain, DOMAIN_NAMES)
        _choice("dtype", self.dtype, DTYPE_NAMES)
        _choice("sidelobe_kernel", self.sidelobe_kernel, KERNEL_NAMES)
        _choice("sampler", self.sampler, FIXED_SAMPLER_NAMES)
        check_device(self.device)
        if not isinstance(self.n_uavs, int) or isinstance(self.n_uavs, bool) or self.n_uavs < 2:
            raise ValueError(f"n_uavs must be an integer >= 2, got {self.n_uavs!r}")
        if self.n_uavs > MAX_UAVS:
            raise ValueError(f"n_uavs must be <= {MAX_UAVS}, got {self.n_uavs}: the simulator solves an "
                             "N x N directivity problem every step, so time and memory per step grow like N^2 "
                             "to N^3 (measured cost: docs/architecture.md, Limits)")
        for name in ("agent_id", "info_oracle"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        _positive("wavelength", self.wavelength)
        _positive("dt", self.dt)
        if not isinstance(self.max_cycles, int) or isinstance(self.max_cycles, bool) or self.max_cycles < 1:
            raise ValueError(f"max_cycles must be an integer >= 1, got {self.max_cycles!r}")
        for name in ("x_range", "y_range", "z_range"):
            lo, hi = _pair(name, getattr(self, name))
            if not lo < hi:
                low_name, high_name = ("z_min", "z_max") if name == "z_range" else (f"{name}[0]", f"{name}[1]")
                raise ValueError(f"{name}: {low_name} ({lo}) must be < {high_name} ({hi})")
        if self.z_range[0] < 0:
            raise ValueError(f"z_range: z_min must be >= 0 m (above ground), got {self.z_range[0]}")
        if not (isinstance(self.d_min, (int, float)) and math.isfinite(self.d_min) and self.d_min >= 0):
            raise ValueError(f"d_min must be a finite number >= 0 m, got {self.d_min!r}")
        try:
            check_packable(self.n_uavs, self.x_range, self.y_range, self.z_range, self.d_min)
        except ValueError as e:
            d_max = _max_packable_d_min(self.n_uavs, self.x_range, self.y_range, self.z_range)
            raise ValueError(f"d_min {self.d_min} m is too large: {e}; allowed: 0 <= d_min <= {d_max:.4g} m "
                             f"for n_uavs={self.n_uavs} in this airspace") from None
        bs = tuple(self.bs_position)
        if len(bs) != 3 or not all(math.isfinite(float(v)) for v in bs):
            raise ValueError(f"bs_position must be three finite coordinates in metres, got {self.bs_position!r}")
        for name in ("wind_speed", "position_noise", "wind_speed_noise", "wind_direction_noise", "action_penalty",
                     "sidelobe_weight"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not (isinstance(self.wind_direction, (int, float)) and not isinstance(self.wind_direction, bool)
                and math.isfinite(self.wind_direction)):
            raise ValueError(f"wind_direction must be a finite angle in radians, got {self.wind_direction!r}")
        if not isinstance(self.n_levels, int) or isinstance(self.n_levels, bool) or self.n_levels < 2:
            raise ValueError(f"n_levels must be an integer >= 2, got {self.n_levels!r}")
        if self.mainlobe is not None and not (isinstance(self.mainlobe, (int, float)) and 0 <= self.mainlobe < math.pi):
            raise ValueError(f"mainlobe must be null (first-null region) or an angle in [0, pi) rad, got {self.mainlobe!r}")
        for name in ("wind_params", "motion_params", "sampler_params"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name} must be a mapping, got {getattr(self, name)!r}")
        self._validate_timing_noise_sharing()
        self._check_models()
        return self

    def _validate_timing_noise_sharing(self) -> None:
        """Beam timing, estimation-noise and sharing fields (one clear error each)."""
        _choice("beam_timing", self.beam_timing, BEAM_TIMING_NAMES)
        _choice("shared", self.shared, SHARED_NAMES)
        _integer("beam_substeps", self.beam_substeps, 1)
        if self.sidelobe_substeps is not None:
            _integer("sidelobe_substeps", self.sidelobe_substeps, 1, "null (every beam sub-step) or ")
            if self.beam_substeps % self.sidelobe_substeps:
                raise ValueError(f"sidelobe_substeps ({self.sidelobe_substeps}) must divide beam_substeps "
                                 f"({self.beam_substeps}) or be null (every beam sub-step)")
        _integer("obs_delay_steps", self.obs_delay_steps, 0)
        if self.consensus_rounds is not None:
            _integer("consensus_rounds", self.consensus_rounds, 0, "null (the exact mean) or ")
        for name in ("observe_velocity", "observe_filter"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if self.displacement_frame == "swarm" and self.observation == "paper" and not self.observe_velocity:
            raise ValueError("displacement_frame: swarm changes the displacement and velocity columns; observation: "
                             "paper has neither (its x, y, z stay absolute): use observation: local or observe_velocity: true")
        if self.phase_frame != "centre" and self.shared != "phasor":
            raise ValueError(f"phase_frame: {self.phase_frame} rotates the UAV's phase columns by the phase of the "
                             f"shared mean phasor, which shared: {self.shared} does not give the UAVs; allowed: shared: "
                             f"phasor, or phase_frame: centre")
        if self.phase_frame == "shared" and self.observation == "paper" and not self.observe_filter:
            raise ValueError("phase_frame: shared rotates the cos_delta / sin_delta and kf_re / kf_im columns; "
                             "observation: paper has none of them: use observation: local or observe_filter: true")
        if self.phase_frame == "both" and self.observation == "paper":
            raise ValueError("phase_frame: both adds the rotated cos_delta / sin_delta columns beside the local "
                             "observation's own; observation: paper has none: use observation: local")
        for name in ("velocity_noise", "position_bias_sigma", "wind_speed_bias_sigma", "wind_direction_bias_sigma"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        for name in ("position_bias_tau", "wind_bias_tau"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0 seconds, got {v!r}")
        v = self.comm_range
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and v > 0 and not math.isnan(v)):
            raise ValueError(f"comm_range must be a number > 0 metres (.inf: every pair), got {v!r}")

    def _check_models(self) -> None:
        """Build the wind, motion and sampler once (one env, CPU, no random draws) so that their own
        parameter checks run when the config loads."""
        check_wind(self.wind, self.n_uavs, speed=self.wind_speed, direction=self.wind_direction, **self.wind_params)
        try:
            make_motion(self.motion, 1, self.n_uavs, z_range=tuple(self.z_range), **self.motion_params)
        except (TypeError, ValueError) as e:
            raise ValueError(f"motion_params for motion {self.motion!r}: {e}") from None
        try:
            make_sampler(self.sampler, **self.sampler_params)
        except (TypeError, ValueError) as e:
            raise ValueError(f"sampler_params for sampler {self.sampler!r}: {e}") from None

    @classmethod
    def from_dict(cls, fields: dict) -> "EnvConfig":
        """A validated EnvConfig from plain data such as ``to_dict()`` wrote (a run's or policy file's ``env``)."""
        return _build(merge_fields({}, fields, source="the saved env config"))

    def replace(self, source: str = "the changed fields", /, **changes) -> "EnvConfig":
        """A validated copy with ``changes`` (EnvConfig field names); ValueError names a bad field, and an unknown
        one as in ``source`` (e.g. ``"--set"``, what the user typed them as)."""
        return _build(merge_fields(self.to_dict(), changes, source=source))

    def for_evaluation(self, info_oracle: bool = True) -> "EnvConfig":
        """This scenario as every evaluation runs it: the continuous action mode (all evaluation
        policies output weights in [0, 1]; a policy trained on discrete levels maps them itself),
        ``sidelobe_weight`` 1 (a weight of M is a training choice: every policy is scored on the same
        reward, D / M), ``agent_reward`` shared (per-UAV training signals are not scored) and ``info_oracle``
        as given."""
        return self.replace(action_mode=EVALUATION_ACTION_MODE, sidelobe_weight=1.0, agent_reward="shared",
                            info_oracle=info_oracle)

    def to_dict(self) -> dict:
        """Plain-data form (lists for tuples) suitable for YAML/JSON."""
        out = dataclasses.asdict(self)
        for k, v in out.items():
            if isinstance(v, tuple):
                out[k] = list(v)
        return out


def check_device(device, available: bool = False) -> None:
    """Raise ValueError naming ``device`` unless it names a torch device (``cpu``, ``cuda``, ``cuda:N``, ...);
    ``available``: and this machine has it (a config written on a GPU machine still reads on a CPU one)."""
    import torch

    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise ValueError(f"device {device!r} is not a torch device; allowed: cpu, cuda, cuda:N") from None
    if available and dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r}: this machine has no CUDA device (torch {torch.__version__}); "
                         "allowed: cpu")


MAX_SEED = 2**63 - 1  #: the largest seed accepted: a signed 64-bit integer (numpy's int64, torch's int64 tensors)
SB3_MAX_SEED = 2**32 - 1  #: the largest seed of an SB3 run: SB3 seeds numpy's legacy generator (below 2**32)


def _bound_text(top: int) -> str:
    """``top`` as written in a message: 2**k - 1 where it is one, else the number."""
    k = (top + 1).bit_length() - 1
    return f"2**{k} - 1" if top + 1 == 1 << k and k > 8 else str(top)


def check_seed(seed, what: str = "seed", top: int = MAX_SEED, none_ok: bool = True) -> None:
    """Raise ValueError naming ``what`` unless ``seed`` is an integer in [0, ``top``] (or None, where ``none_ok``)."""
    import numbers

    if seed is None and none_ok:
        return
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= int(seed) <= top:
        allowed = f"an integer in [0, {_bound_text(top)}]" + (" or None" if none_ok else "")
        raise ValueError(f"{what} must be {allowed}, got {seed!r}")


def _choice(name: str, value: Any, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"unknown {name} {value!r}; allowed: {', '.join(map(str, allowed))}")


def _integer(name: str, value: Any, low: int, alternatives: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} must be {alternatives}an integer >= {low}, got {value!r}")


def _positive(name: str, value: Any) -> None:
    if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _max_packable_d_min(n: int, x_range, y_range, z_range) -> float:
    """Largest d_min (m) that passes motion.check_packable's volume bound for n UAVs (bisection)."""
    lx, ly, lz = (float(b) - float(a) for a, b in (x_range, y_range, z_range))
    fits = lambda d: n * math.pi / 6.0 * d ** 3 <= PACKING_DENSITY * (lx + d) * (ly + d) * (lz + d)
    lo, hi = 0.0, max(lx, ly, lz) + 1.0
    while fits(hi):  # only for tiny n; the bound grows like n^(-1/3)
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo


def _pair(name: str, value: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair [low, high] of numbers in metres, got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return lo, hi


FIELD_NAMES = tuple(f.name for f in dataclasses.fields(EnvConfig))
_TUPLE_FIELDS = ("x_range", "y_range", "z_range", "bs_position")


_FLOAT_FIELDS = ("wind_speed", "wind_direction", "wavelength", "dt", "d_min", "position_noise", "wind_speed_noise",
                 "wind_direction_noise", "action_penalty", "velocity_noise", "position_bias_sigma", "position_bias_tau",
                 "wind_speed_bias_sigma", "wind_direction_bias_sigma", "wind_bias_tau", "comm_range")


def preset_names() -> list[str]:
    """Names of the bundled presets (e.g. ``paper-8``, ``paper-16``)."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def _read_yaml(path: Path) -> dict:
    return read_yaml_mapping(path, what="environment config")


def _build(fields: dict) -> EnvConfig:
    """EnvConfig from plain fields (YAML lists become tuples, integers in float fields floats), validated."""
    fields = dict(fields)
    for k in _TUPLE_FIELDS:
        if k in fields and isinstance(fields[k], list):
            fields[k] = tuple(fields[k])
    for k in _FLOAT_FIELDS:
        if isinstance(fields.get(k), int) and not isinstance(fields.get(k), bool):
            fields[k] = float(fields[k])
    return EnvConfig(**fields).validate()


def merge_fields(base: dict, updates: dict, *, source: str) -> dict:
    """Merge ``updates`` into ``base`` after checking every key is a known EnvConfig field."""
    unknown = sorted(set(updates) - set(FIELD_NAMES))
    if unknown:
        close = {k: difflib.get_close_matches(k, FIELD_NAMES, n=1) for k in unknown}
        hint = "".join(f" (did you mean {c[0]!r} for {k!r}?)" for k, c in close.items() if c)
        raise ValueError(f"unknown config key(s) {unknown} in {source}{hint}; allowed: {', '.join(FIELD_NAMES)}")
    out = dict(base)
    out.update(updates)
    return out


def load_env_config(preset: Optional[str] = None, path: Optional[str | Path] = None, **overrides) -> EnvConfig:
    """Build and validate an EnvConfig from a preset name, a YAML file and keyword overrides.

    Later sources win: defaults < preset < file < overrides. A YAML file may itself name a
    ``preset:``. Raises ValueError for unknown keys, unknown presets and invalid values.
    (``preset`` may also be an EnvConfig, kept for older callers: use ``cfg.replace(**overrides)``.)
    """
    if isinstance(preset, EnvConfig):
        fields = preset.to_dict()
    else:
        fields = {}
    file_fields = _read_yaml(Path(path)) if path is not None else {}
    preset_name = preset if isinstance(preset, str) else file_fields.pop("preset", None)
    file_fields.pop("preset", None)
    if preset_name is not None:
        p = preset_path(preset_name) if isinstance(preset_name, str) else None
        if p is None or not p.is_file():
            raise ValueError(f"unknown preset {preset_name!r}; allowed: {', '.join(preset_names())}")
        fields = merge_fields(fields, _read_yaml(p), source=f"preset {preset_name}")
    fields = merge_fields(fields, file_fields, source=str(path))
    fields = merge_fields(fields, overrides, source="keyword overrides")
    return _build(fields)
