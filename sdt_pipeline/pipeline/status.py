"""What a bead's result is worth: its status, and the warnings that set it.

Statuses (``summary.csv``'s ``status``, ``fit.json``'s ``status``, the report's headline, the
terminal line of each bead; :data:`STATUSES`):

- ``fitted``: G0 and Γ with errors that can be taken at face value; any warning is informative.
- ``fitted_with_warnings``: fitted, but at least one warning changes what the numbers are worth
  (each listed on the terminal line, at the top of the report and in ``fit.json``).
- ``failed``: the bead had something to analyse but gave no result (settings that do not load,
  no recording readable, too few speeds left, the fit failed, a check of the settings against
  the images failed, its results could not be written).
- ``skipped``: the bead had nothing to analyse (none of its recordings is left once those its
  settings exclude are left out); nothing was written for it but its report saying so.

Every warning of a bead is an :class:`Issue` whose severity is set where it is made:

- ``"warning"`` (changes what a number is worth): a speed left out of the fit (an excluding
  flag, :data:`sdt_pipeline.flags.EXCLUDED_FLAGS`, or no steady frame); a speed flagged with a
  word not in :data:`NEUTRAL_FLAGS`; a fit finding of severity "warning" (set where it is made,
  :mod:`sdt_pipeline.fit.diagnostics`: χ² improbably large and errors scaled by the Birge ratio,
  a law that does not describe the data, a fit at the edge of the model's range, equal
  weights, Γ poorly constrained, G0 or Γ not determined, the DOLFINx check disagreeing...); a
  check of the settings against the images of severity "warning". Severities are never read
  from a message's words: every warning is a :class:`~sdt_pipeline.findings.Finding` record
  (:func:`issue_of`).
- ``"info"`` (the numbers stand as quoted): a recording skipped (unreadable, no rpm; the others
  are fitted and ``--strict`` counts it), an overlay not drawn, the flags of
  :data:`NEUTRAL_FLAGS`, the fit's informative warnings (few points, error bars larger than the
  scatter).
- ``"failure"``: a check whose failure fails the bead with its message.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass

from sdt_pipeline import flags
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit import FitResult

__all__ = [
    "LEFT_OUT",
    "NEUTRAL_FLAGS",
    "SEVERITIES",
    "STATUSES",
    "Issue",
    "check_issues",
    "fit_issues",
    "flags_markdown",
    "issue_of",
    "speed_issues",
    "status_of",
    "worth_changing",
]

#: Each status and what it means (the README's table is checked against it).
STATUSES: dict[str, str] = {
    "fitted": "G0 and Γ with errors that can be taken at face value; any warning is informative",
    "fitted_with_warnings": "fitted, but a warning changes what the numbers are worth",
    "failed": "something to analyse, but no result (the message says why)",
    "skipped": "nothing to analyse (every recording excluded by the settings)",
}
#: The kind of the issue of a speed left out of the fit (a flagged one's is ``speed``).
LEFT_OUT = "speed:left_out"
#: "warning" changes what a number is worth, "info" does not, "failure" fails the bead.
SEVERITIES = ("warning", "info", "failure")
#: Per-rpm flags that do not change what the bead's numbers are worth: the speed is fitted as
#: it is and the flag only informs (the records of :data:`sdt_pipeline.flags.FLAGS` whose
#: severity is "info" or "informative").
NEUTRAL_FLAGS: tuple[str, ...] = flags.NEUTRAL_FLAGS


@dataclass(frozen=True)
class Issue:
    """One warning of a bead.

    Attributes
    ----------
    text : str
        The full warning (``summary.csv``'s message, the report, ``fit.json``).
    severity : {"warning", "info", "failure"}
        See the module docstring.
    short : str
        A few words for the terminal line (``text`` when empty).
    kind : str
        Where it comes from: ``recording_skipped``, ``setting_unmatched``, ``speed``, ``fit``,
        ``check``, ``overlay``.
    """

    text: str
    severity: str
    short: str = ""
    kind: str = ""

    def to_dict(self) -> dict:
        """The issue as a JSON object (``fit.json``'s ``sample_warnings``)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Issue:
        """Inverse of :meth:`to_dict`."""
        return cls(**{k: str(data.get(k, "")) for k in ("text", "severity", "short", "kind")})

    @property
    def terminal(self) -> str:
        """The words printed on the bead's terminal line."""
        return self.short or self.text


def plan_issues(problems: tuple[str, ...], unmatched: tuple[tuple[str, str], ...]) -> list[Issue]:
    """The issues of a bead's listing: each recording left out (``recording_skipped``) and
    each settings entry matching no recording (``setting_unmatched``, said as such)."""
    return [
        *(Issue(p, "info", p, "recording_skipped") for p in problems),
        *(Issue(text, "info", short, "setting_unmatched") for text, short in unmatched),
    ]


def speed_issues(
    label: str,
    rpm: float,
    cell: object,
    *,
    measured: bool,
    excluded: Sequence[str] = flags.EXCLUDED_FLAGS,
    missing: str = "no steady frame",
    verb: str = "fitted",
) -> tuple[bool, Issue | None]:
    """Whether a speed enters the fit, and its warning (if any): a bead's, or with the drop's
    ``excluded``, ``missing`` and ``verb`` a drop's.

    Parameters
    ----------
    label : str
        How the speed is named, e.g. ``"9000 rpm (B1_9000rpm)"``.
    rpm : float
        Its rotation rate.
    cell : str
        Its ``flags`` cell.
    measured : bool
        Whether it has a measured aspect ratio (a drop: Γ).
    excluded : sequence of str, keyword-only
        The flags that leave it out (a bead's: :data:`~sdt_pipeline.flags.EXCLUDED_FLAGS`).
    missing : str, keyword-only
        What is missing when it is not measured, in words (``"no Γ"``).
    verb : str, keyword-only
        What a speed left out is not (``"used"``).
    """
    if not measured:
        text = f"{label}: {missing} measured, not {verb}"
        short = f"{rpm:g} rpm left out ({missing})"
        return False, Issue(text, "warning", short, LEFT_OUT)
    if out := sorted(set(flags.split(cell)) & set(excluded)):
        words = ", ".join(out)
        advice = "".join(f": {flags.ADVICE[w]}" for w in out if w in flags.ADVICE)
        short = f"{rpm:g} rpm left out ({words}){advice}"
        text = f"{label}: not {verb} ({words}){advice}"
        return False, Issue(text, "warning", short, LEFT_OUT)
    words = flags.split(cell)
    if shown := [f for f in words if f not in flags.INFORMATIVE_FLAGS]:
        worrying = [f for f in shown if f not in NEUTRAL_FLAGS]
        severity = "warning" if worrying else "info"
        short = f"{rpm:g} rpm flagged {', '.join(worrying or shown)}"
        return True, Issue(f"{label}: flagged {', '.join(shown)}", severity, short, "speed")
    return True, None


def issue_of(finding: Finding, source: str) -> Issue:
    """The :class:`Issue` of a finding made where its warning arose: its severity kept as it
    was set there (never read from the wording); ``source`` is where it comes from (``fit``,
    ``check``), the issue's ``kind`` ``source:finding.kind``."""
    return Issue(finding.message, finding.severity, finding.terminal, f"{source}:{finding.kind}")


def fit_issues(result: FitResult) -> list[Issue]:
    """The fit's findings (:attr:`FitResult.findings`), with the severity each was made with."""
    return [issue_of(f, "fit") for f in result.findings]


def check_issues(findings: Iterable[Finding]) -> list[Issue]:
    """Issues of the checks of the settings against the images (their severity kept)."""
    return [issue_of(f, "check") for f in findings]


def worth_changing(issues: Iterable[Issue]) -> list[Issue]:
    """The issues that change what the numbers are worth (severity "warning")."""
    return [i for i in issues if i.severity == "warning"]


def status_of(issues: Sequence[Issue]) -> str:
    """``fitted_with_warnings`` when an issue changes what the numbers are worth, else
    ``fitted`` (for a bead that was fitted)."""
    return "fitted_with_warnings" if worth_changing(issues) else "fitted"


def _flag_row(word: str, meaning: str, *, frame: bool, drop: bool) -> str:
    """One row of :func:`flags_markdown`."""
    carried = frame and word in flags.CARRIED_FRAME_FLAGS
    per_speed = not frame or carried
    if word in flags.EXCLUDED_FLAGS:
        fit = "speed left out"
    elif word in flags.DROP_EXCLUDED_FLAGS:
        fit = "speed left out of a drop's Γ"
    elif frame and word in flags.DROP_UNUSABLE_FRAME_FLAGS:
        fit = "frame not used"
    else:
        fit = "fitted"
    where = "frame" if frame else "speed"
    if carried:
        where = "frame; speed when most of its frames"
    if drop:
        where += " (drops)"
    # a drop's frame flags leave frames out (neutral); a speed left out of its Γ is a warning
    neutral = word in NEUTRAL_FLAGS or (drop and word not in flags.DROP_EXCLUDED_FLAGS)
    status = "fitted_with_warnings" if per_speed and not neutral else "–"
    return f"| `{word}` | {where} | {meaning} | {fit} | {status} |"


def flags_markdown() -> str:
    """The README's table of every flag word (:mod:`sdt_pipeline.flags`): where it is set, what
    it means, whether it leaves the speed out of the fit, and whether it makes a fitted bead
    ``fitted_with_warnings``."""
    rows = [
        "| flag | set on | meaning | in the fit | bead status |",
        "| --- | --- | --- | --- | --- |",
    ]
    rows += [_flag_row(w, m, frame=True, drop=False) for w, m in flags.FRAME_FLAGS.items()]
    rows += [_flag_row(w, m, frame=True, drop=True) for w, m in flags.DROP_FRAME_FLAGS.items()]
    for word, meaning in flags.RPM_FLAGS.items():
        drop = word in flags.DROP_EXCLUDED_FLAGS and word not in flags.EXCLUDED_FLAGS
        rows.append(_flag_row(word, meaning, frame=False, drop=drop))
    return "\n".join(rows) + "\n"
