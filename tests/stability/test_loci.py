"""The rightmost pole of a root locus, by hand."""

from __future__ import annotations

import numpy as np

from toolbox.stability import Locus


def test_rightmost_pole_and_where_it_occurs():
    roots = np.array([[-1 + 1j, -1 - 1j], [0.5, -3.0], [-0.2, -0.1]])
    locus = Locus("p", "p [-]", np.array([1.0, 2.0, 3.0]), roots, "loop", 2.0)
    assert locus.max_real_part == 0.5
    assert locus.parameter_at_max == 2.0
