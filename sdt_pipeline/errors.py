"""Exceptions with messages meant for the user: each names the file (or input) and the problem."""

from __future__ import annotations


class SDTError(Exception):
    """Base class of the errors that the command-line programs report as one line."""


class ConfigError(SDTError, ValueError):
    """A missing, malformed or inconsistent ``experiment.toml`` (or command-line setting)."""


class RecordingError(SDTError):
    """A recording that cannot be read or analysed (unreadable, truncated, no bead, ...)."""


class RunLogError(RecordingError):
    """A run's instrument log that cannot be used (unreadable, a column missing, times not
    increasing, not covering the video): the run's recording cannot be analysed."""


class InputTableError(SDTError, ValueError):
    """A table of measurements that cannot be fitted (missing columns, NaN, too few rows...)."""


class FitInputError(SDTError, ValueError):
    """An argument of the fit that is not a table: R0, densities, method, thresholds..."""


class FitError(SDTError):
    """A fit that could not produce a result."""
