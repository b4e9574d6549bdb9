"""Wind models for the UAV swarm (batched torch). See docs/wind_and_motion.md."""
from .base import WindModel
from .registry import BASIC_WIND_MODELS, DEFAULT_RANDOM_TYPES
from .composite import RandomWind, RandomWindSchedule, WindSchedule
from .dryden import W20_BY_INTENSITY, DrydenWind, dryden_scales
from .factory import COMPOSITE_WIND_MODELS, WIND_MODELS, check_wind, make_wind
from .models import (ConstantWind, GustWind, PaperTurbulenceWind, ShearWind, log_profile,
                     one_minus_cosine, power_profile)

__all__ = [
    "WindModel", "ConstantWind", "ShearWind", "PaperTurbulenceWind", "DrydenWind", "GustWind",
    "WindSchedule", "RandomWindSchedule", "RandomWind", "make_wind", "WIND_MODELS",
    "BASIC_WIND_MODELS", "COMPOSITE_WIND_MODELS", "DEFAULT_RANDOM_TYPES", "check_wind",
    "dryden_scales", "W20_BY_INTENSITY", "log_profile", "power_profile", "one_minus_cosine",
]
