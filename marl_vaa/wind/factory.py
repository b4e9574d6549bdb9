"""``make_wind``: build a wind model by name."""
from __future__ import annotations

import inspect

import torch

from .base import WindModel
from .composite import RandomWind, RandomWindSchedule, WindSchedule
from .dryden import DrydenWind
from .models import ConstantWind, GustWind, PaperTurbulenceWind, ShearWind

__all__ = ["make_wind", "WIND_MODELS"]

WIND_MODELS = {
    "constant": ConstantWind,
    "shear": ShearWind,
    "paper_turbulence": PaperTurbulenceWind,
    "dryden": DrydenWind,
    "gust": GustWind,
    "schedule": WindSchedule,
    "random_schedule": RandomWindSchedule,
    "random": RandomWind,
}


def make_wind(name: str, n_envs: int, n_uavs: int, *, device="cpu", dtype=torch.float32, **params) -> WindModel:
    """Build wind model ``name`` for ``n_envs`` x ``n_uavs``.

    Names: constant, shear, paper_turbulence, dryden, gust, schedule, random_schedule, random.
    ``schedule`` takes ``segments=[(t_start_s, name_or_model[, params]), ...]``;
    ``random_schedule`` takes ``types=[names]``, ``type_params``, ``mean_dwell``, ``max_switches``.
    For both, remaining ``params`` (e.g. speed, direction) are defaults of every named sub-model.
    Raises ValueError for an unknown name or bad parameter values.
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
        types = params.pop("types", ("constant", "shear", "paper_turbulence", "dryden", "gust"))
        type_params = params.pop("type_params", None) or {}
        sched_kw = {k: params.pop(k) for k in ("mean_dwell", "max_switches") if k in params}
        models = []
        for n in types:
            if isinstance(n, WindModel):
                models.append(n)
                continue
            if n in ("random", "random_schedule", "schedule"):
                raise ValueError(f"random_schedule types must be basic models, got {n!r}")
            models.append(make_wind(n, n_envs, n_uavs, **kw, **{**params, **type_params.get(n, {})}))
        return RandomWindSchedule(models, **sched_kw)
    _check_params(name, params)
    return WIND_MODELS[name](n_envs, n_uavs, **kw, **params)


def _check_params(name: str, params: dict) -> None:
    """ValueError naming the unknown parameters of wind model ``name`` and the ones it accepts."""
    sig = inspect.signature(WIND_MODELS[name].__init__)
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return
    allowed = [k for k, p in sig.parameters.items()
               if k not in ("self", "n_envs", "n_uavs", "device", "dtype") and p.kind is not p.VAR_POSITIONAL]
    bad = [k for k in params if k not in allowed]
    if bad:
        raise ValueError(f"wind model {name!r} has no parameter(s) {', '.join(map(repr, bad))}; "
                         f"allowed: {', '.join(allowed)}")
