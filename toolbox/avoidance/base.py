"""What every obstacle-avoidance filter shares: the protocol and the identity filter."""

from __future__ import annotations

from typing import NamedTuple, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from toolbox.sensors import Scan

__all__ = ["Filter", "PassThrough", "PassThroughMemory"]

M = TypeVar("M")


class Filter(Protocol[M]):
    """A reactive filter between controller and clamp (SPEC §4).

    It holds parameters only; what it remembers or wants logged is the memory it takes and
    returns.

    Attributes
    ----------
    name : str
        Registry key.
    """

    name: str

    def init(self, n: int) -> M:
        """Memory for a batch of ``n`` robots before their first tick."""
        ...

    def step(
        self,
        command: NDArray[np.float64],
        scan: Scan,
        state: NDArray[np.float64],
        target: NDArray[np.float64],
        memory: M,
    ) -> tuple[NDArray[np.float64], M]:
        """Safe commands ``(n, 2)`` from commands, the latest scan, states and targets."""
        ...


class PassThroughMemory(NamedTuple):
    """The identity filter remembers nothing."""


class PassThrough:
    """The identity filter, registry name ``"none"``: the command passes unchanged.

    Examples
    --------
    >>> f = PassThrough()
    >>> cmd = np.array([[0.5, 0.1]])
    >>> f.step(cmd, None, np.zeros((1, 5)), np.zeros((1, 2)), f.init(1))[0]
    array([[0.5, 0.1]])
    """

    name = "none"

    def init(self, n: int) -> PassThroughMemory:
        """Empty memory."""
        return PassThroughMemory()

    def step(
        self,
        command: NDArray[np.float64],
        scan: Scan | None,
        state: NDArray[np.float64],
        target: NDArray[np.float64],
        memory: PassThroughMemory,
    ) -> tuple[NDArray[np.float64], PassThroughMemory]:
        """Return the command unchanged."""
        return command, memory
