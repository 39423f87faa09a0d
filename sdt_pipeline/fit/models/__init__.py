"""The forward-model protocol the fit talks to, and its implementations for an elastic bead.

A forward model predicts the measured shape quantity — the aspect ratio d = d_max/d_min — of
the sample over the angular velocity omega, given the sample's radius at rest R0 and the
density difference delta_rho, from a few named parameters. :class:`ForwardModel`
(:mod:`.protocol`) is the written protocol; the fit's least-squares problem
(:mod:`sdt_pipeline.fit.problem`) needs nothing else. Implementations, one module each:

:class:`ElasticModel` (:mod:`.elastic`)
    An elastic bead given in the solver's units as ``d(alpha, beta)`` with ``alpha =
    delta_rho R0² omega² / G0`` and ``beta = Gamma / (G0 R0)``: the model table of a
    strain-energy law (:func:`solver.load_table`), the paper's asymptote, or any callable.
    Parameters ``(ln_G0, beta)``; the law's own parameters (``law_params`` of the table's
    provenance) are fixed ones.
:class:`LawModel` (:mod:`.law`)
    The model table of a law over its parameter (:func:`solver.load_law_table`: Mooney–Rivlin
    ``c2``, Gent ``1/Jm``) with that parameter fitted too: ``(ln_G0, beta, q)``. With the
    parameter fixed, the table's slice is an :class:`ElasticModel` (:meth:`LawModel.at`).
    :class:`LawSpec`: what a fit reports about its law.
:class:`FEModel` (:mod:`.fe`)
    The direct DOLFINx solve (:func:`solver.sweep`) of one law, with the same parameters:
    the reference a table is checked against (the law and law parameters are the table's).

A further model (a rotating liquid drop with the one parameter Gamma) is one more module
implementing :class:`ForwardModel`.
"""

from sdt_pipeline.fit.models.elastic import (
    REL_STEP,
    AspectRatioSource,
    ElasticModel,
    ElasticSource,
)
from sdt_pipeline.fit.models.fe import FEModel, FESolution
from sdt_pipeline.fit.models.law import LawModel, LawSpec, coordinate_name
from sdt_pipeline.fit.models.protocol import (
    ForwardModel,
    Parameter,
    cauchy_number,
    fitted_parameters,
)

__all__ = [
    "REL_STEP",
    "AspectRatioSource",
    "ElasticModel",
    "ElasticSource",
    "FEModel",
    "FESolution",
    "ForwardModel",
    "LawModel",
    "LawSpec",
    "Parameter",
    "cauchy_number",
    "coordinate_name",
    "fitted_parameters",
]
