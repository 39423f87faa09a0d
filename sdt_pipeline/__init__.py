"""sdt-pipeline: shear modulus and interfacial energy of soft beads from spinning drop tensiometer
recordings.

Stages (one package or module each): ``config`` (experiment.toml), ``recordings`` (find and
read videos), ``image`` (per-frame image analysis: segmentation, sub-pixel edges, walls, shape),
``measure`` (per-frame and per-rpm tables with quality checks), ``fit`` (G0 and Gamma; a liquid
drop's Gamma), ``pipeline`` (the batch run behind ``sdt-analyze``), ``overlay`` and ``report``
(figures), ``synth`` (synthetic recordings with known truth). The command-line programs in
``cli`` only parse arguments and call these. The forward models are the ``solver`` package's.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("sdt-pipeline")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
