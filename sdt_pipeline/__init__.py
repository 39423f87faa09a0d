"""sdt-pipeline: shear modulus and interfacial energy of soft beads from spinning drop tensiometer
recordings.

For notebooks and scripts, the top level offers (imported on first use, so that
``import sdt_pipeline`` stays fast):

- :func:`analyze` (``sdt-analyze`` as a function) returning an :class:`Analysis`, and
  :meth:`Analysis.load` for the results of an earlier run;
- :func:`fit_series` and :func:`fit_measurements` (G0 and Γ from aspect ratios against ω,
  ``sdt-fit``), :class:`FitResult`; :func:`fit_drop` (a liquid drop's Γ), :class:`DropModel`
  (the rotating-drop model: Γ, Δρ, volume -> shape at any ω);
- :func:`load_experiment` (an ``experiment.toml``), :func:`omega_from_rpm`,
  :func:`rpm_from_omega`, the error :class:`SDTError`.

Stages (one module each): ``config`` (experiment.toml), ``recordings`` (find and read videos),
``segment`` and ``boundary`` (per-frame image analysis), ``measure`` (per-frame and per-rpm
tables with quality checks), ``fit`` (G0 and Gamma), ``overlay``, ``figures`` and ``report``
(figures and pages), ``synth`` (synthetic recordings with known truth). The command-line
programs in ``cli`` only parse arguments and call these.
"""

from sdt_pipeline._lazy import lazy_exports

# Name -> the module (relative to this package, or absolute) that defines it.
_EXPORTS = {
    "analyze": "api",
    "Analysis": "api",
    "SampleResult": "api",
    "fit_series": "fit",
    "fit_measurements": "fit",
    "FitResult": "fit",
    "fit_drop": "drop.fit",
    "DropFitResult": "drop.result",
    "load_experiment": "config",
    "omega_from_rpm": "physics",
    "rpm_from_omega": "physics",
    "SDTError": "errors",
}

_ELSEWHERE = {"DropModel": "solver.drop_model"}

_lazy_getattr, _lazy_dir = lazy_exports(__name__, _EXPORTS, globals(), elsewhere=_ELSEWHERE)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("sdt-pipeline")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "0.0.0+unknown"


def __getattr__(name: str) -> object:
    # __version__ too when first asked for: importlib.metadata costs ~0.06 s of the start of
    # every process, the frame stage's workers included, which never ask
    if name == "__version__":
        globals()[name] = value = _version()
        return value
    return _lazy_getattr(name)


def __dir__() -> list[str]:
    return sorted({*_lazy_dir(), "__version__"})


__all__ = ["__version__", *_EXPORTS, *_ELSEWHERE]
