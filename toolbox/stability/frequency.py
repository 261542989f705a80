"""Frequency responses of a loop for Bode and Nyquist plots: ``L``, ``S`` and ``T``."""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from numpy.typing import NDArray

from toolbox.stability.margins import Margins, _check_siso, margins_sweep

__all__ = ["FrequencyData", "frequency_data"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FrequencyData:
    """Loop, sensitivity and complementary sensitivity on a frequency grid.

    Attributes
    ----------
    omega : ndarray
        Frequencies [rad/s].
    loop, sensitivity, complementary : ndarray of complex
        ``L``, ``S = 1/(1 + L)`` and ``T = L/(1 + L)`` there.
    name : str
        Which loop.
    dt : float or None
        Sample time of a discrete loop [s].
    margins : Margins or None
        Margins to mark.
    """

    omega: Array
    loop: NDArray[np.complex128]
    sensitivity: NDArray[np.complex128]
    complementary: NDArray[np.complex128]
    name: str
    dt: float | None = None
    margins: Margins | None = None


def frequency_data(
    loop: control.TransferFunction,
    name: str,
    *,
    omega_min: float = 1e-2,
    omega_max: float = 1e3,
    points: int = 2000,
) -> FrequencyData:
    """Evaluate ``L``, ``S`` and ``T`` of a loop on a logarithmic frequency grid.

    Parameters
    ----------
    loop : control.TransferFunction
        SISO loop ``L``, continuous or discrete.
    name : str
        Label of the loop (the plots' legend).
    omega_min, omega_max : float
        Frequency range [rad/s]; capped at the Nyquist frequency ``π/dt`` for a discrete
        loop.
    points : int
        Number of frequencies.

    Returns
    -------
    FrequencyData
        ``L``, ``S = 1/(1 + L)`` and ``T = L/(1 + L)`` on the grid, and the loop's margins
        (:func:`margins_sweep`).

    Examples
    --------
    >>> fd = frequency_data(control.tf([1.0], [1.0, 1.0, 0.0]), "L", points=50)
    >>> bool(np.allclose(fd.sensitivity + fd.complementary, 1.0))
    True
    """
    loop = _check_siso(loop)
    top = omega_max if loop.isctime() else min(omega_max, math.pi / loop.dt)
    w = np.geomspace(omega_min, top, points)
    # python-control evaluates the loop at s = jω or z = e^{jω dt} (``TransferFunction.__call__``
    # is the same in every supported release; ``FrequencyResponseData.complex`` is not).
    x = 1j * w if loop.isctime() else np.exp(1j * w * loop.dt)
    h = np.asarray(loop(x), dtype=complex).reshape(-1)
    sens = np.asarray(1.0 / (1.0 + h), dtype=complex)
    comp = np.asarray(h * sens, dtype=complex)
    dt = None if loop.isctime() else float(loop.dt)
    return FrequencyData(w, h, sens, comp, name, dt, margins_sweep(loop))
