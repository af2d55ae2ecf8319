"""The physics check at the documented 40 seeds: the half of the paper's phenomenon that
the simulator reproduces (slow: about 4 minutes on one core)."""

import pytest

from sadem.evaluation.physics_check import check_physics


@pytest.mark.slow
def test_rigid_objects_are_pokeable_and_flippable_and_soft_ones_resist_poking():
    rates = check_physics(seeds=40)
    assert rates["rigid"]["poke"] >= 0.9
    assert rates["rigid"]["flip"] >= 0.6
    assert rates["soft"]["poke"] <= rates["rigid"]["poke"] - 0.3
