"""The amplitude-recovery table of docs/model.md section 4 (marl_vaa.bench.amplitude_recovery)."""

import math

from marl_vaa.bench.amplitude_recovery import markdown, recovery_table


def test_recovery_table_orders_weightings_and_respects_the_bound():
    r = recovery_table(8, 0.10, swarms=24, seed=3)
    bound_db = 10 * math.log10(8)  # D <= N for spacings >> lambda
    assert r["oracle"][0] <= bound_db + 0.1
    assert r["oracle"][0] > r["phase_rule"][0] > r["uniform"][0]
    assert recovery_table(8, 0.10, swarms=24, seed=3) == r  # seeded


def test_small_displacement_keeps_uniform_weights_near_the_oracle():
    r = recovery_table(16, 0.001, swarms=8, seed=0)
    assert abs(r["uniform"][0] - r["oracle"][0]) < 0.3
    text = markdown([(16, 0.001, r)], 8, 0)
    assert "| 16 | 0.1 cm |" in text and "--swarms 8 --seed 0" in text
