"""Former name of :mod:`marl_vaa.artifacts` (kept so existing imports keep working)."""

from .artifacts import *  # noqa: F401,F403
from .artifacts import __all__  # noqa: F401
