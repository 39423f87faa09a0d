"""What a(beta), b(beta) of the paper's large-deformation law are to the fit: a protocol.

Its own module, below both users: :class:`~sdt_pipeline.fit.inputs.FitOptions` names it as the
type of its ``coefficients``, and :mod:`~sdt_pipeline.fit.paper` (which imports the inputs)
evaluates it.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["Coefficients"]


class Coefficients(Protocol):
    """a(beta), b(beta) of the large-deformation law (as :class:`solver.ABCoefficients`);
    optional ``beta_max`` and ``source``."""

    def a(self, beta: ArrayLike) -> np.ndarray: ...

    def b(self, beta: ArrayLike) -> np.ndarray: ...

    def beta_for_b(self, B: float) -> float | np.ndarray: ...
