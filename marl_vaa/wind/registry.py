"""The basic (non-composite) wind models by name, and building one with checked parameters.

The composite models (:mod:`.composite`) combine basic models by these names; :mod:`.factory`
adds the composite names on top (``WIND_MODELS``) and is what the rest of the package calls.
"""
from __future__ import annotations

import inspect

import torch

from .base import WindModel
from .dryden import DrydenWind
from .models import ConstantWind, GustWind, PaperTurbulenceWind, ShearWind

__all__ = ["BASIC_WIND_MODELS", "DEFAULT_RANDOM_TYPES", "make_basic_wind", "check_wind_params"]

#: name -> class of every wind model that is not built from other models
BASIC_WIND_MODELS: dict[str, type[WindModel]] = {
    "constant": ConstantWind,
    "shear": ShearWind,
    "paper_turbulence": PaperTurbulenceWind,
    "dryden": DrydenWind,
    "gust": GustWind,
}
#: the wind types ``random`` and ``random_schedule`` draw from when none are given
DEFAULT_RANDOM_TYPES: tuple[str, ...] = tuple(BASIC_WIND_MODELS)


def check_wind_params(name: str, cls: type[WindModel], params: dict) -> None:
    """ValueError naming the parameters of ``params`` that wind model ``name`` (class ``cls``) does not take."""
    sig = inspect.signature(cls.__init__)
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return
    allowed = [k for k, p in sig.parameters.items()
               if k not in ("self", "n_envs", "n_uavs", "device", "dtype") and p.kind is not p.VAR_POSITIONAL]
    bad = [k for k in params if k not in allowed]
    if bad:
        raise ValueError(f"wind model {name!r} has no parameter(s) {', '.join(map(repr, bad))}; "
                         f"allowed: {', '.join(allowed)}")


def make_basic_wind(name: str, n_envs: int, n_uavs: int, *, device="cpu", dtype=torch.float32,
                    **params) -> WindModel:
    """Build basic wind model ``name`` (one of ``BASIC_WIND_MODELS``) for ``n_envs`` x ``n_uavs``.

    ``params`` are the model's constructor arguments (speed in m/s, direction in rad, ...);
    raises ValueError for an unknown name, an unknown parameter or a bad value.
    """
    if name not in BASIC_WIND_MODELS:
        raise ValueError(f"unknown basic wind model {name!r}; allowed: {', '.join(BASIC_WIND_MODELS)}")
    cls = BASIC_WIND_MODELS[name]
    check_wind_params(name, cls, params)
    return cls(n_envs, n_uavs, device=device, dtype=dtype, **params)
