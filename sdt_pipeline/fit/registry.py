"""The fit methods by name: the one list the fit, the pipeline and both CLIs use.

Adding a method is one module defining a :class:`~sdt_pipeline.fit.inputs.FitMethod` (a
function ``fit(series, inputs, options) -> FitResult``, usually ending in
:func:`~sdt_pipeline.fit.assemble.assemble_result`) and one entry below.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from sdt_pipeline.fit import contour_method, forward, paper
from sdt_pipeline.fit.inputs import FitMethod

__all__ = ["DEFAULT_METHOD", "METHODS"]

#: name -> method, in the order the help texts list them (read-only).
METHODS: Mapping[str, FitMethod] = MappingProxyType(
    {method.name: method for method in (forward.METHOD, paper.METHOD, contour_method.METHOD)}
)
#: The method used when none is named.
DEFAULT_METHOD = forward.METHOD.name
