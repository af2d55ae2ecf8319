"""The shipped success maps were measured with the shipped low-level agent (Sec. IV-B:
the maps Eq. 5 reads come from the agent that executes the decisions)."""

import hashlib
import math

from sadem.agents.checkpoint import shipped_low_level
from sadem.reward.success_map import PAPER_GRID, SHIPPED_MAPS, load_map_directory


def test_shipped_maps_come_from_the_shipped_low_level_agent():
    maps = load_map_directory(SHIPPED_MAPS)
    agent = shipped_low_level("single")
    identity = f"{agent.name} sha256:{hashlib.sha256(agent.read_bytes()).hexdigest()[:16]}"
    assert maps
    for key, smap in maps.items():
        assert smap.meta.policy == identity, key
        assert smap.is_complete, key
        assert smap.meta.trials == 10, key
        assert smap.meta.grid == PAPER_GRID, key


def test_shipped_maps_cover_both_strategies_rigid_and_two_soft_levels():
    maps = load_map_directory(SHIPPED_MAPS)
    for strategy in ("poke", "flip"):
        levels = {k_s for (name, s, k_s) in maps if name == "box" and s == strategy}
        assert math.inf in levels, strategy
        assert len(levels - {math.inf}) >= 2, (strategy, levels)
