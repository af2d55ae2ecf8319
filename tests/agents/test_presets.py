"""The named presets: the stiffness and hint variants differ from their bases only in what
they see."""

from __future__ import annotations

from dataclasses import replace

import pytest

from sadem.agents.config import PRESETS, get_preset
from sadem.envs.manipulate import HINT, SOFTNESS


@pytest.mark.parametrize("base", ["cpu-object", "mid-object"])
def test_stiffness_preset_adds_only_the_softness_condition(base: str) -> None:
    plain, seeing = get_preset(base), get_preset(f"{base}-stiffness")
    assert SOFTNESS not in plain.spec.conditions
    assert seeing.spec.conditions == (*plain.spec.conditions, SOFTNESS)
    same_spec = replace(seeing.spec, conditions=plain.spec.conditions)
    assert replace(seeing, name=plain.name, spec=same_spec) == plain


def test_unknown_preset_names_the_value_and_the_choices() -> None:
    with pytest.raises(ValueError, match="'mid-objet'.*mid-object-stiffness"):
        get_preset("mid-objet")
    assert all(PRESETS[name].name == name for name in PRESETS)


def test_the_hint_preset_adds_only_the_scripted_proposal_to_the_object_cloud() -> None:
    base, hinted = get_preset("cpu-object-stiffness"), get_preset("cpu-object-stiffness-hint")
    assert hinted.spec.clouds[0].features == (*base.spec.clouds[0].features, HINT)
    assert hinted.spec.clouds[1:] == base.spec.clouds[1:]
    same_spec = replace(hinted.spec, clouds=base.spec.clouds)
    assert replace(hinted, name=base.name, spec=same_spec) == base
