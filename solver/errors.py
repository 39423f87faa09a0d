"""Exceptions of the forward models (importable without DOLFINx)."""

from __future__ import annotations


class FEMUnavailableError(ImportError):
    """DOLFINx (the ``fem`` extra) is needed for this feature but cannot be imported."""

    def __init__(self, feature: str, cause: BaseException | None = None) -> None:
        why = f" ({type(cause).__name__}: {cause})" if cause is not None else ""
        super().__init__(
            f"{feature} needs DOLFINx, which could not be imported{why}. Install the 'fem' "
            "extra (pip install 'sdt-pipeline[fem]') or use a conda-installed DOLFINx; "
            "the precomputed model table works without it."
        )
        self.feature = feature


class SolverConvergenceError(RuntimeError):
    """The nonlinear FE solve failed even after step cutting.

    Attributes
    ----------
    reason : str
        PETSc SNES converged-reason name of the last failed attempt.
    last_alpha : float
        Largest load alpha that did converge (0.0 if none).
    """

    def __init__(self, message: str, *, reason: str, last_alpha: float) -> None:
        super().__init__(f"{message} (SNES reason {reason}; last converged alpha = {last_alpha:g})")
        self.reason = reason
        self.last_alpha = last_alpha


class SpuriousModeWarning(UserWarning):
    """An FE state has unstable directions at fixed volume (``State.negative_modes > 0``).

    On a mesh too coarse for the load (large beta * alpha) these are mesh-scale artefacts, not
    physics: the state is not trustworthy; use a finer mesh (the default mesh is free of them
    over the whole model table).
    """
