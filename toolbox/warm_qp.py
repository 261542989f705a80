"""One OSQP problem of fixed sparsity, updated and re-solved every tick.

The per-tick filters and controllers (:mod:`toolbox.avoidance.safety_filter`, and any other
that re-solves one small problem each tick) set a problem up once with OSQP's public API
and then change only its numbers. For problems this small, OSQP's Python layer costs more
than its C solver: measured on the ``qp`` filter's median problem (3 variables, 5 barrier
rows, 35 ADMM iterations with polishing), ``OSQP.update`` plus ``OSQP.solve`` took 65 µs a
tick of which OSQP's own ``run_time`` was 28 µs. The Python layer clamps the bounds to
``OSQP_INFTY``, fills a cache for its adjoint derivatives, and copies every field of the
solver's ``info`` into a new namespace on each solve. :class:`WarmQP` does the one of those
that changes the result (the clamp) and calls the extension's own ``update_data_vec``,
``update_data_mat`` and ``solve``, the calls that layer makes: 35 µs a tick for the same
solutions, bit for bit and iteration for iteration (tested against the public API).

Where the extension object is not found (another OSQP release), the public API is used,
``solve(raise_error=False)`` included, and only speed changes.

Examples
--------
>>> import scipy.sparse as sp
>>> qp = WarmQP(sp.eye(2, format="csc"), np.zeros(2), sp.eye(2, format="csc"),
...             np.array([-1.0, -1.0]), np.array([1.0, 1.0]), verbose=False, polishing=True)
>>> qp.update(q=np.array([-3.0, 0.5]))         # minimise |z|²/2 + q·z in the box
>>> solved, z, _ = qp.solve()
>>> solved, np.round(z, 6)
(True, array([ 1. , -0.5]))
"""

from __future__ import annotations

from typing import Any

import numpy as np
import osqp
from numpy.typing import NDArray

__all__ = ["WarmQP"]

#: The methods of OSQP's extension solver object that :class:`WarmQP` calls.
_EXTENSION_METHODS = ("update_data_vec", "update_data_mat", "solve", "info", "solution")


class WarmQP:
    """An OSQP problem set up once and updated in place, with a lean solve.

    Parameters
    ----------
    P : scipy.sparse matrix, shape (n, n)
        Upper triangle of the cost's Hessian (OSQP's ``P``).
    q : ndarray, shape (n,)
        Linear cost.
    A : scipy.sparse matrix, shape (m, n)
        Constraint matrix; its sparsity is fixed for the problem's life.
    l, u : ndarray, shape (m,)
        Lower and upper bounds (``±inf`` allowed).
    public : bool, optional
        Use OSQP's public ``update`` and ``solve(raise_error=False)`` even where the
        extension object is found (for the equivalence test).
    **settings
        OSQP settings, passed to ``OSQP.setup``.
    """

    def __init__(
        self,
        P: Any,  # noqa: N803 (OSQP's names)
        q: NDArray[np.float64],
        A: Any,  # noqa: N803
        l: NDArray[np.float64],  # noqa: E741 (OSQP's name)
        u: NDArray[np.float64],
        *,
        public: bool = False,
        **settings: Any,
    ) -> None:
        self._osqp = osqp.OSQP()
        self._osqp.setup(P, q, A, l, u, **settings)
        self.infinity = float(osqp.constant("OSQP_INFTY"))
        ext = getattr(self._osqp, "_solver", None)
        usable = ext is not None and all(hasattr(ext, name) for name in _EXTENSION_METHODS)
        self._ext = None if public or not usable else ext

    @property
    def lean(self) -> bool:
        """Whether the extension's calls are used (False: OSQP's public API)."""
        return self._ext is not None

    def update(
        self,
        *,
        q: NDArray[np.float64] | None = None,
        l: NDArray[np.float64] | None = None,  # noqa: E741 (OSQP's name)
        u: NDArray[np.float64] | None = None,
        Ax: NDArray[np.float64] | None = None,  # noqa: N803
        Px: NDArray[np.float64] | None = None,  # noqa: N803
    ) -> None:
        """Replace the problem's vectors and matrix values (every nonzero, in CSC order).

        Parameters
        ----------
        q : ndarray, shape (n,), optional
            Linear cost.
        l, u : ndarray, shape (m,), optional
            Bounds; ``±inf`` is clamped to ``±OSQP_INFTY`` as OSQP's own ``update`` does.
        Ax : ndarray, optional
            Every stored value of ``A``.
        Px : ndarray, optional
            Every stored value of ``P``'s upper triangle.

        Raises
        ------
        ValueError
            Where OSQP refuses the update (a wrong size).
        """
        if self._ext is None:
            given = {"q": q, "l": l, "u": u, "Ax": Ax, "Px": Px}
            self._osqp.update(**{k: v for k, v in given.items() if v is not None})
            return
        if q is not None or l is not None or u is not None:
            lo = None if l is None else np.maximum(l, -self.infinity)
            hi = None if u is None else np.minimum(u, self.infinity)
            self._check(self._ext.update_data_vec(q, lo, hi), "update_data_vec")
        if Ax is not None or Px is not None:
            self._check(self._ext.update_data_mat(Px, None, Ax, None), "update_data_mat")

    def warm_start(self, x: NDArray[np.float64]) -> None:
        """Start the next solve from the primal point ``x`` (OSQP's ``warm_start(x=x)``).

        Parameters
        ----------
        x : ndarray, shape (n,)
            The primal start.
        """
        if self._ext is None:
            self._osqp.warm_start(x=x)
        else:
            self._check(self._ext.warm_start(x, None), "warm_start")

    def solve(self) -> tuple[bool, NDArray[np.float64], int]:
        """Solve from the last solution (warm start).

        Returns
        -------
        solved : bool
            OSQP's status is ``OSQP_SOLVED`` (compared by name; any other status, the
            inaccurate ones included, is not solved).
        x : ndarray, shape (n,)
            The primal iterate (a copy; not a solution unless ``solved``).
        iterations : int
            ADMM iterations.
        """
        if self._ext is None:
            result = self._osqp.solve(raise_error=False)
            info, x = result.info, result.x
        else:
            failed = self._ext.solve() != 0  # an error code: no solve was made
            info, x = self._ext.info, self._ext.solution.x
            if failed:
                return False, x, int(info.iter)
        return info.status_val == osqp.SolverStatus.OSQP_SOLVED, x, int(info.iter)

    @staticmethod
    def _check(code: int, call: str) -> None:
        if code != 0:
            raise ValueError(f"WarmQP: OSQP's {call} refused the update (error code {code})")
