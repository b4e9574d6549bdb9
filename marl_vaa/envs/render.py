"""``render()`` of the environments: an RGB frame of the swarm and its beam around the base station.

The beam window is computed by ``marl_vaa.physics.pattern.beam_window`` and drawn by
``marl_vaa.report.plots.swarm_frame`` (plain arrays in, an image out).
"""

from __future__ import annotations

import numpy as np

from ..physics.pattern import beam_window


def render_rgb(core, env: int = 0) -> np.ndarray:
    """An RGB image (H, W, 3) uint8: the swarm's displacement (left) and the beam around the BS (right)."""
    from ..report.plots import swarm_frame

    off, pat = beam_window(core, env)
    m = core.metrics
    return swarm_frame(core.init_positions[env].cpu().numpy(), core.positions[env].cpu().numpy(),
                       core.weights[env].cpu().numpy(), float(core.t[env]), off, pat, float(m.D_dB[env]),
                       float(m.M_dB[env]))
