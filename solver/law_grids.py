"""The grids of the law tables: how each law's parameter is tabulated (:class:`LawGrid`,
:data:`LAW_GRIDS`), the beta nodes (:data:`LAW_BETA_NODES`) and where each table is shipped.

The choice of the nodes and of each column's top is explained in :mod:`solver.law_table`, which
loads and interpolates the tables (and offers these names too); building them is
:mod:`solver.build_law`'s. No scipy: the pipeline's cache keys read :data:`LAW_GRIDS` before
the frames are measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from solver.table import DATA_DIR

__all__ = ["LAW_BETA_NODES", "LAW_GRIDS", "LawGrid", "law_table_path"]

#: beta nodes of the law tables, interpolated in ln(1 + beta): from beta = 0.5 on these give
#: ~1e-5 in d on the neo-Hookean table's data (its 25 uniform nodes subsampled); the node at
#: 0.25 is there because d changes fastest with beta near 0 (without it: 1.7e-3 in d at
#: beta ~ 0.2 near the top of the table; the neo-Hookean table, nodes 0 and 0.5 in beta, is
#: 3.9e-3 off there).
LAW_BETA_NODES = (0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.5, 8.0, 10.0, 12.0)


@dataclass(frozen=True)
class LawGrid:
    """How a law's parameter is tabulated.

    Attributes
    ----------
    law, parameter : str
        The law (a name of :data:`solver.laws.LAWS`) and its parameter (``"c2"``, ``"Jm"``).
    coordinate : str
        The table coordinate ``q``: ``parameter`` itself, or ``"1/<parameter>"``.
    nodes : tuple of float
        q nodes, increasing.
    top : {"d", "neo-hookean"}
        Where a column ends: where d reaches :meth:`d_top`, or at the neo-Hookean bead's top
        at the same beta (see the module docstring).
    top_drop : float
        ``top="d"``: the top is ``D_TOP - top_drop * (q / q_max)**4`` (smooth in q: the
        default mesh has spurious modes below D_TOP near c2 = 1/2 at beta ~ 12).
    """

    law: str
    parameter: str
    coordinate: str
    nodes: tuple[float, ...]
    top: str
    top_drop: float = 0.0

    def d_top(self, q: float, d_top: float) -> float:
        """The aspect ratio where a ``top="d"`` column at q ends (``d_top`` at q = 0)."""
        return d_top - self.top_drop * (float(q) / self.nodes[-1]) ** 4

    @property
    def inverse(self) -> bool:
        """Whether the coordinate is the parameter's inverse."""
        return self.coordinate == f"1/{self.parameter}"

    def to_coordinate(self, value: float) -> float:
        """q of a parameter value (``1/Jm``; ``inf`` -> 0)."""
        value = float(value)
        return (0.0 if math.isinf(value) else 1.0 / value) if self.inverse else value

    def to_parameter(self, q: float) -> float:
        """The parameter value of q (``Jm = 1/q``; 0 -> inf)."""
        q = float(q)
        return (math.inf if q == 0.0 else 1.0 / q) if self.inverse else q

    def solved_law(self, q: float) -> tuple[str, dict[str, float]]:
        """The law and parameters the FE solves at q (the limit q = 0 of an inverse coordinate
        is the neo-Hookean law)."""
        value = self.to_parameter(q)
        if math.isinf(value):
            return "neo-hookean", {}
        return self.law, {self.parameter: value}

    @property
    def parameter_range(self) -> tuple[float, float]:
        """The tabulated range of the parameter, ``(lo, hi)`` (Gent: ``(3, inf)``)."""
        ends = sorted(self.to_parameter(q) for q in (self.nodes[0], self.nodes[-1]))
        return ends[0], ends[1]

    def range_text(self) -> str:
        """The tabulated range in words: ``"c2 in [0, 0.5]"``, ``"Jm >= 3"``."""
        lo, hi = self.parameter_range
        if math.isinf(hi):
            return f"{self.parameter} >= {lo:g}"
        return f"{self.parameter} in [{lo:g}, {hi:g}]"


#: The tabulated laws (the pilot study behind the nodes is in the module docstring).
LAW_GRIDS: dict[str, LawGrid] = {
    grid.law: grid
    for grid in (
        LawGrid(
            "mooney-rivlin",
            "c2",
            "c2",
            (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.475, 0.5),
            top="d",
            top_drop=2.7,
        ),
        LawGrid(
            "gent",
            "Jm",
            "1/Jm",
            (0.0, 1 / 48, 1 / 24, 1 / 12, 7 / 48, 11 / 48, 1 / 3),
            top="neo-hookean",
        ),
    )
}


def law_table_path(law: str) -> Path:
    """The shipped table of ``law`` (``solver/data/model_table_<law>.npz``)."""
    return DATA_DIR / f"model_table_{law}.npz"
