"""Warnings as records: :class:`Finding` (kind, severity, message, the settings keys concerned).

A finding is made where the warning arises (a check of the settings against the images in
:mod:`sdt_pipeline.checks`, a diagnostic of the fit in :mod:`sdt_pipeline.fit.diagnostics`, a
check of a drop's Γ), with its severity set there; what a sample's result is worth
(:mod:`sdt_pipeline.pipeline.status`) is computed from the severities, never from the wording
of a message.

Severities (:data:`SEVERITIES`):

- ``"info"``: the numbers stand as quoted; the finding only informs;
- ``"warning"``: the numbers may be off, or their errors not taken at face value;
- ``"failure"``: the result cannot be trusted (it is not reported as fitted).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["SEVERITIES", "Finding", "Severity", "worst_severity"]

Severity = Literal["info", "warning", "failure"]
#: The severities, mildest first.
SEVERITIES: tuple[str, ...] = ("info", "warning", "failure")


@dataclass(frozen=True)
class Finding:
    """One warning, with what it means for the result.

    Attributes
    ----------
    kind : str
        What found it: a check's name (``walls``, ``long_axis``...) or a fit warning's kind
        (``chi2_large``, ``law_inadequate``...); stable, for programs.
    severity : {"info", "warning", "failure"}
        See the module docstring.
    message : str
        One line for a person, naming the keys that could be wrong and the values that disagree.
    keys : tuple[str, ...]
        The settings concerned, as ``table.key`` (``optics.pixel_size_um``); empty when none is.
    short : str
        A few words for a terminal line (``message`` when empty).

    Examples
    --------
    >>> f = Finding("walls", "failure", "the walls are 942 px apart ...", ("optics.pixel_size_um",))
    >>> f.to_dict()["severity"]
    'failure'
    """

    kind: str
    severity: Severity
    message: str
    keys: tuple[str, ...] = ()
    short: str = ""

    def __post_init__(self) -> None:
        if self.severity not in SEVERITIES:
            raise ValueError(f"severity must be one of {SEVERITIES}, got {self.severity!r}")

    @property
    def terminal(self) -> str:
        """The words for a terminal line."""
        return self.short or self.message

    def to_dict(self) -> dict[str, object]:
        """The finding as a JSON object (``fit.json``)."""
        return {
            "kind": self.kind,
            "severity": self.severity,
            "message": self.message,
            "keys": list(self.keys),
            "short": self.short,
        }

    @classmethod
    def from_dict(cls, data: dict) -> Finding:
        """Inverse of :meth:`to_dict`."""
        return cls(
            str(data["kind"]),
            str(data["severity"]),  # type: ignore[arg-type]
            str(data["message"]),
            tuple(str(k) for k in data.get("keys", ())),
            str(data.get("short", "")),
        )


def worst_severity(findings: object) -> str | None:
    """The most severe severity among ``findings`` (an iterable of :class:`Finding`), None
    when there is none."""
    ranks = [SEVERITIES.index(f.severity) for f in findings]  # type: ignore[attr-defined]
    return SEVERITIES[max(ranks)] if ranks else None
