"""``make_wind``: build any wind model, basic or composite, by name (the package's one wind registry)."""
from __future__ import annotations

import torch

from .base import WindModel
from .composite import RandomWind, RandomWindSchedule, WindSchedule
from .registry import BASIC_WIND_MODELS, DEFAULT_RANDOM_TYPES, check_wind_params, make_basic_wind

__all__ = ["make_wind", "WIND_MODELS", "BASIC_WIND_MODELS", "COMPOSITE_WIND_MODELS", "check_wind"]

#: name -> class of the wind models built from other models
COMPOSITE_WIND_MODELS: dict[str, type[WindModel]] = {
    "schedule": WindSchedule,
    "random_schedule": RandomWindSchedule,
    "random": RandomWind,
}
#: every wind model name the configs accept (``EnvConfig.wind``), basic ones first
WIND_MODELS: dict[str, type[WindModel]] = {**BASIC_WIND_MODELS, **COMPOSITE_WIND_MODELS}


def make_wind(name: str, n_envs: int, n_uavs: int, *, device="cpu", dtype=torch.float32, **params) -> WindModel:
    """Build wind model ``name`` for ``n_envs`` x ``n_uavs``.

    Names: ``WIND_MODELS`` (constant, shear, paper_turbulence, dryden, gust, schedule,
    random_schedule, random). ``schedule`` takes ``segments=[(t_start_s, name_or_model[, params]), ...]``;
    ``random_schedule`` takes ``types=[names]``, ``type_params``, ``mean_dwell`` (s), ``max_switches``.
    For both, remaining ``params`` (e.g. speed in m/s, direction in rad) are defaults of every named
    sub-model. Raises ValueError for an unknown name or bad parameter values.
    """
    if name not in WIND_MODELS:
        raise ValueError(f"unknown wind model {name!r}; allowed: {sorted(WIND_MODELS)}")
    kw = dict(device=device, dtype=dtype)
    if name == "schedule":
        segments = params.pop("segments", None)
        if not segments:
            raise ValueError("schedule needs segments=[(t_start_s, name_or_model[, params]), ...]")
        built = []
        for seg in segments:
            if not isinstance(seg, (tuple, list)) or len(seg) not in (2, 3):
                raise ValueError(f"bad schedule segment {seg!r}; expected (t_start_s, name_or_model[, params])")
            t0, model = seg[0], seg[1]
            if isinstance(model, str):
                model = make_wind(model, n_envs, n_uavs, **kw, **{**params, **(seg[2] if len(seg) == 3 else {})})
            built.append((t0, model))
        return WindSchedule(built)
    if name == "random_schedule":
        types = params.pop("types", DEFAULT_RANDOM_TYPES)
        type_params = params.pop("type_params", None) or {}
        sched_kw = {k: params.pop(k) for k in ("mean_dwell", "max_switches") if k in params}
        models = []
        for n in types:
            if isinstance(n, WindModel):
                models.append(n)
                continue
            if n in COMPOSITE_WIND_MODELS:
                raise ValueError(f"random_schedule types must be basic models, got {n!r}")
            models.append(make_wind(n, n_envs, n_uavs, **kw, **{**params, **type_params.get(n, {})}))
        return RandomWindSchedule(models, **sched_kw)
    if name in BASIC_WIND_MODELS:
        return make_basic_wind(name, n_envs, n_uavs, **kw, **params)
    check_wind_params(name, WIND_MODELS[name], params)
    return WIND_MODELS[name](n_envs, n_uavs, **kw, **params)


def check_wind(name: str, n_uavs: int, *, speed: float = 5.0, direction: float = 0.0, **params) -> None:
    """Raise ValueError (prefixed ``wind_params``) if wind model ``name`` rejects these parameters.

    Builds the model once for one environment on the CPU (no random draws), so every value the model
    checks is checked when a config loads, not when the simulator is first built.
    """
    try:
        make_wind(name, 1, n_uavs, speed=speed, direction=direction, **params)
    except (TypeError, ValueError) as e:
        hint = (f" (wind_params {params} came with the scenario or config: with another wind model give its own "
                f"parameters too, wind_params={{}} for its defaults, env.wind_params={{}} in a training config)"
                if params and "has no parameter" in str(e) else "")
        raise ValueError(f"wind_params for wind {name!r}: {e}{hint}") from None
