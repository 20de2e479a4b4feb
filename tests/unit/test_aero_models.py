"""The aero models are one list (``copterlab.airframe.validate.AERO_MODELS``, name →
packed code): every listed model loads from an airframe file, passes the rules and packs
its own code; a name not in the list is one line naming the key; the ground-effect
models likewise (docs/contributing.md, "An aero model")."""

from __future__ import annotations

import pytest
from test_airframe_bad_input import FILE, fails, propulsion_dict

from copterlab import aero
from copterlab.aero import A_GE, A_MODEL, pack_aero
from copterlab.airframe.loader import airframe_from_dict
from copterlab.airframe.validate import AERO_MODELS, GROUND_EFFECTS


def test_the_packed_codes_are_the_lists():
    assert (aero.MODEL_OFF, aero.MODEL_BEM, aero.MODEL_LUMPED) == (
        AERO_MODELS["off"], AERO_MODELS["bem"], AERO_MODELS["lumped"])
    assert len(set(AERO_MODELS.values())) == len(AERO_MODELS)
    assert len(set(GROUND_EFFECTS.values())) == len(GROUND_EFFECTS)


@pytest.mark.parametrize("model", sorted(AERO_MODELS))
def test_every_listed_model_loads_and_packs_its_code(model):
    d = propulsion_dict()
    d["aero"] = {"model": model}
    af = airframe_from_dict(d, file=FILE)
    assert af.aero.model == model
    assert pack_aero(af)[A_MODEL] == AERO_MODELS[model]


@pytest.mark.parametrize("ge", sorted(GROUND_EFFECTS))
def test_every_listed_ground_effect_packs_its_code(ge):
    d = propulsion_dict()
    d["aero"] = {"model": "bem", "ground_effect": ge}
    assert pack_aero(airframe_from_dict(d, file=FILE))[A_GE] == GROUND_EFFECTS[ge]


def test_an_unlisted_model_is_one_line_naming_the_listed_ones():
    d = propulsion_dict()
    d["aero"] = {"model": "cfd"}
    e = fails(d, "aero.model", "must be one of")
    assert e.rule == "must be one of " + ", ".join(sorted(AERO_MODELS)) + ", got 'cfd'"
