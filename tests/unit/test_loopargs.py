"""The compiled loop's arrays as typed bundles (copterlab.sim.loop.loopargs): one builder, and
every caller of the loop passes exactly the one bundle type."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from copterlab.sim.loop.loopargs import (
    LOOP_FIELDS,
    BatchArgs,
    FleetArgs,
    LoopArgs,
    build,
    empty,
    loop_args,
    loop_args_type,
)

jit_on = pytest.mark.skipif(numba.config.DISABLE_JIT, reason="nothing is compiled")


def _fields(**change):
    a = {k: np.zeros((2,) * nd, dtype=dt) for k, (dt, nd) in LOOP_FIELDS.items()}
    a.update(change)
    return a


def test_read_fields_are_made_c_contiguous_writable_copies():
    P = np.arange(12.0).reshape(3, 4)[:, 1]  # a strided view
    L = np.arange(3, dtype=np.int32)  # another integer width
    Q = np.zeros(3)
    Q.flags.writeable = False
    A = build(LoopArgs, **_fields(P=P, L=L, Q=Q))
    for k in ("P", "L", "Q"):
        a = getattr(A, k)
        assert a.flags.c_contiguous and a.flags.writeable, k
        assert a.dtype == LOOP_FIELDS[k][0], k
    assert np.array_equal(A.P, P) and np.array_equal(A.L, L)
    assert numba.typeof(A) == loop_args_type()


def test_written_fields_are_never_copied():
    B = np.zeros(5)
    A = build(LoopArgs, **_fields(B=B))
    assert A.B is B  # the loop's writes land in the caller's array
    with pytest.raises(TypeError, match="LoopArgs.B: the loop writes it"):
        build(LoopArgs, **_fields(B=np.zeros(10)[::2]))
    ro = np.zeros((2, 2))
    ro.flags.writeable = False
    with pytest.raises(TypeError, match="LoopArgs.X"):
        build(LoopArgs, **_fields(X=ro))
    with pytest.raises(TypeError, match="LoopArgs.FLAGS"):
        build(LoopArgs, **_fields(FLAGS=np.zeros(2)))  # float flags
    with pytest.raises(TypeError, match="LoopArgs.G: needs 1 dimensions, got 2"):
        build(LoopArgs, **_fields(G=np.zeros((2, 2))))
    with pytest.raises(TypeError, match="exactly the fields"):
        build(LoopArgs, B=B)


def test_loop_args_is_the_builder():
    a = _fields()
    assert loop_args(*(a[k] for k in LOOP_FIELDS)) == build(LoopArgs, **a)


@jit_on
def test_the_compiled_builder_refuses_a_wrong_field():
    from numba import njit
    from numba.core.errors import TypingError

    @njit
    def f(x):
        z = np.zeros(1)
        z2 = np.zeros((1, 1))
        i = np.zeros(1, dtype=np.int64)
        return loop_args(z, i, z, x, z, z, z, z, z, z, z2, z2, z2, z2, i, z, z2).P.shape[0]

    assert f(np.zeros(3)) == 3
    with pytest.raises(TypingError, match="LoopArgs.P"):
        f(np.zeros(6)[::2])


@jit_on
def test_every_caller_passes_the_one_bundle_type():
    """A single run (with and without a board), a batch (with a board: SP, EP) and a
    fleet: each compiled version of run_steps takes the one LoopArgs type (numba.typeof
    of a built instance), the batch and fleet kernels theirs."""
    import gymnasium as gym

    import copterlab.envs  # noqa: F401  (registers the ids)
    from copterlab.airframe import load_airframe
    from copterlab.envs.fleet import _fly_kernel
    from copterlab.missions import load_mission
    from copterlab.sim.flights.flight import fly_mission
    from copterlab.sim.loop.batch import batch_kernel, simulate_batch
    from copterlab.sim.loop.stages import run_steps

    af = load_airframe("tricopter")
    assert fly_mission(af, load_mission("hover"), controller="pid").exit_status == "completed"
    simulate_batch(af, "hover", n=2, duration_s=0.5,
                   overrides={"mass_kg": np.array([1.0, 1.1]) * af.mass_kg})
    env = gym.make_vec("copterlab/Hover-v0", num_envs=2,
                       vectorization_mode="vector_entry_point")
    env.reset(seed=1)
    env.step(np.zeros((2, *env.single_action_space.shape)))
    fleet = env.unwrapped.fleet
    A = fleet.args()
    env.step(np.zeros((2, *env.single_action_space.shape)))
    # built once, of the fleet's own arrays (the kernel's writes land in them)
    assert fleet.args() is A and A.B is fleet.B and A.k is fleet.k and A.P is fleet.P
    env.close()
    want = loop_args_type()
    sigs = list(run_steps.signatures)
    assert sigs and all(s[0] == want for s in sigs), sigs
    # the batch's and the fleet's loops are typed inside their kernels: their bundles
    assert all(s[0] == numba.typeof(empty(BatchArgs)) for s in batch_kernel.signatures)
    assert all(s[0] == numba.typeof(empty(FleetArgs)) for s in _fly_kernel.signatures)
    assert batch_kernel.signatures and _fly_kernel.signatures

