"""Expectations shared by several test modules (``from helpers import ...``: pytest puts
``tests/`` on the import path, the folder having no ``__init__.py``)."""

from __future__ import annotations

# The settings of a fluorescent bead in sample_frames' set-up (an experiment.toml).
BEAD_TOML = """
[optics]
pixel_size_um = 2.3
refractive_index = 1.299
[sample]
rho_bead_kg_m3 = 997
rho_fluid_kg_m3 = 1900
"""

# The keys FitResult.to_dict() promises (and so `sdt-fit --format json` and fit.json).
FIT_RESULT_KEYS = (
    "G0_Pa",
    "G0_err_Pa",
    "Gamma_mN_m",
    "Gamma_err_mN_m",
    "beta",
    "beta_err",
    "G0_interval_Pa",
    "Gamma_interval_mN_m",
    "correlation_G0_Gamma",
    "chi2",
    "reduced_chi2",
    "method",
    "n_points",
    "warnings",
    "points",
    "fe_check",
)
