"""The controller registry and the parameter-path registry: one table each, read by
every consumer, and the batch's patches mean what the study paths mean."""

from __future__ import annotations

import numpy as np
import pytest

from copterlab.airframe import load_airframe
from copterlab.control.config import load_gains
from copterlab.control.registry import (
    CONTROLLERS,
    build_controller,
    check_controller,
    controller_names,
)
from copterlab.dynamics import pack_params
from copterlab.errors import InputError
from copterlab.sim.loop.batch_patch import override_names, patch_vehicle
from copterlab.sim.loop.paths import TGT_P, apply_parameters, parameter_paths, patch_table


@pytest.mark.parametrize("name", controller_names())
def test_every_registered_controller_builds_with_its_declared_state_size(name):
    af = load_airframe("tricopter")
    ctrl = build_controller(af, name)
    assert ctrl.kind == name
    assert ctrl.state0.size == CONTROLLERS[name].state_size(af)
    assert ctrl.dynamic_state_mask.shape == ctrl.state0.shape
    assert np.isfinite(ctrl.params).all()


def test_unknown_controller_is_one_line_naming_the_known_ones():
    with pytest.raises(InputError, match=r"--controller: unknown controller 'pd' \(one of "
                                         r"pid, lqr\)"):
        check_controller("pd")


@pytest.mark.parametrize("airframe", ["tricopter", "quad-x-f450"])
def test_batch_patches_equal_the_study_paths_through_pack_params(airframe):
    """For every name the batch patches and a study can vary, patching the packed plant
    array equals re-packing the airframe with the path applied (the same parameter)."""
    af = load_airframe(airframe)
    gains = load_gains(af)
    table = patch_table(af, "pid")
    paths = parameter_paths(af)
    shared = [n for n in table if n in paths and all(t == TGT_P for t, _, _ in table[n][0])]
    assert len(shared) >= 5
    assert set(override_names(af)) == set(table)
    for name in shared:
        value = paths[name] * 1.07
        want = pack_params(apply_parameters(af, gains, {name: value})[0])
        P = pack_params(af)
        ents = table[name][0]
        tgt = np.array([t for t, _, _ in ents], dtype=np.int64)
        idx = np.array([k for _, k, _ in ents], dtype=np.int64)
        op = np.array([o for _, _, o in ents], dtype=np.int64)
        col = np.zeros(len(ents), dtype=np.int64)
        vals = np.array([[value * 3.6 if name == "propulsion.battery.capacity_mah" else value]])
        patch_vehicle(0, P, np.zeros(1), np.zeros(1), np.zeros(1), tgt, idx, op, col, vals,
                      name.startswith("inertia_kg_m2."))
        np.testing.assert_allclose(P, want, rtol=1e-12, atol=1e-15, err_msg=name)
