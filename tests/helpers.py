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

#: The exit code of a forking test's script when this machine takes no fork (``can_fork()``).
NO_FORK_EXIT = 77


def run_forking(code: str) -> None:
    """Run ``code`` in a fresh interpreter (the test process may have loaded MPI or started
    threads: no fork there); skip when it exits with :data:`NO_FORK_EXIT`."""
    import subprocess
    import sys

    import pytest

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    if out.returncode == NO_FORK_EXIT:
        pytest.skip("no fork here (one core, not Linux)")
    assert out.returncode == 0, out.stderr
