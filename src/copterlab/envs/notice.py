"""The environments' first-compile notice (layer 9).

On a cold numba cache an environment compiles its kernels at construction (the task's
trim), at the first ``reset`` (the init kernels) and at the first ``step`` (the fleet's
loop kernel) — about a minute on two cores, which ``gymnasium.make`` or
``gymnasium.utils.env_checker.check_env`` would otherwise spend silently. As numba
starts the first of those compilations, one line goes to stderr
(:func:`copterlab.jit.compile_notice`, once per process), a plain line whether or not
stderr is a terminal: not ``warnings`` (``check_env`` reports an environment's
problems as warnings, and ``-W error`` would make it one) and not ``logging`` (with no
handler configured, as in most training scripts, an INFO record is dropped). On a warm
cache numba compiles nothing and nothing is said.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


class EnvCompiles:
    """Watches an environment's compilations until its first step is done
    (:meth:`done`): ``with compiles(): ...`` around the construction, the resets and
    the first step; then records their total time once, for the next notice's
    "about N s" (:func:`copterlab.jit.record_compile`, as ``"env"``)."""

    def __init__(self) -> None:
        self.open = True
        self.seconds = 0.0
        self.kernels: list[tuple[str, str]] = []

    @contextmanager
    def __call__(self) -> Iterator[None]:
        """A block watched for compilations (nothing, once :meth:`done`)."""
        if not self.open:
            yield
            return
        from copterlab.jit import announce_compiles

        with announce_compiles("env", record=False) as watch:
            yield
        self.seconds += watch.seconds
        self.kernels += watch.kernels

    def done(self) -> None:
        """The first step went through: record what compiled, and watch no more."""
        if not self.open:
            return
        self.open = False
        from copterlab.jit import CompileWatch, record_compile

        total = CompileWatch()
        total.seconds, total.kernels = self.seconds, self.kernels
        record_compile("env", total)
