"""airframe_to_toml: every preset written as TOML reads back as the same airframe."""

from __future__ import annotations

import numpy as np
import pytest

from copterlab.airframe import airframe_to_dict, airframe_to_toml, list_presets, load_airframe
from copterlab.errors import InputError


@pytest.mark.parametrize("name", list_presets())
def test_every_preset_round_trips(tmp_path, name):
    af = load_airframe(name)
    path = tmp_path / f"{name}.toml"
    path.write_text(airframe_to_toml(af, header=("written by the test",)))
    back = load_airframe(str(path))
    assert path.read_text().startswith("# written by the test\n")
    assert back.mass.mass_kg == pytest.approx(af.mass.mass_kg, rel=1e-15)
    np.testing.assert_allclose(back.mass.inertia_kg_m2, af.mass.inertia_kg_m2, rtol=1e-12)
    for r0, r1 in zip(af.rotors, back.rotors, strict=True):
        assert r1.thrust_coeff == pytest.approx(r0.thrust_coeff, rel=1e-12)
        np.testing.assert_allclose(r1.position_m, r0.position_m, atol=1e-15)
    assert airframe_to_dict(back).keys() == airframe_to_dict(af).keys()


def test_a_non_finite_number_is_refused():
    from copterlab.airframe.writer import _value

    with pytest.raises(InputError, match="non-finite"):
        _value(float("nan"))
