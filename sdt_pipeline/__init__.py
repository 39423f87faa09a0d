"""sdt-pipeline: shear modulus and interfacial energy of soft beads from spinning drop tensiometer
recordings.

Stages (one module each): ``config`` (experiment.toml), ``recordings`` (find and read videos),
``segment`` and ``boundary`` (per-frame image analysis), ``measure`` (per-frame and per-rpm
tables with quality checks), ``fit`` (G0 and Gamma), ``overlay`` and ``report`` (figures),
``synth`` (synthetic recordings with known truth). The command-line programs in ``cli`` only
parse arguments and call these.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("sdt-pipeline")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
