"""What a result is worth: the severity of every warning, the bead's status, its terminal line,
``--strict``, and the README's tables of statuses and flags."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest

from sdt_pipeline import pipeline
from sdt_pipeline.cli import analyze
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit import diagnostics
from sdt_pipeline.pipeline import bead as bead_module
from sdt_pipeline.pipeline.status import (
    Issue,
    flags_markdown,
    issue_of,
    speed_issues,
    status_of,
)

ROOT = Path(__file__).resolve().parents[1]
# the bead's fit and the drop's (sdt_pipeline/drop/: its Γ and its checks)
FIT_SOURCES = "\n".join(
    p.read_text() for d in ("fit", "drop") for p in (ROOT / "sdt_pipeline" / d).rglob("*.py")
)
CHI2_WARNING = (
    "chi²/dof = 40 (p = 1e-30): the model does not describe the points within their error"
    " bars (...); the statistical errors were therefore scaled up by sqrt(chi²/dof) = 6.32"
)


CHI2_FINDING = Finding("chi2_large", "warning", CHI2_WARNING, (), "chi²/dof = 40 (errors ×6.3)")


def test_every_fit_finding_kind_is_made_in_the_fit_sources():
    """Each kind of FIT_FINDING_KINDS is made in the fit's sources with its severity."""
    for kind, severity in diagnostics.FIT_FINDING_KINDS.items():
        assert re.search(rf'Finding\(\s*"{kind}",\s*"{severity}"', FIT_SOURCES), kind
        assert severity in diagnostics.SEVERITIES
    made = set(re.findall(r'Finding\(\s*"(\w+)"', FIT_SOURCES))
    assert made == set(diagnostics.FIT_FINDING_KINDS)


def test_a_status_follows_the_severity_of_the_record_not_its_words():
    """The same words, severity "info": no warning; reworded, severity "warning": a warning."""
    quiet = Finding("chi2_large", "info", CHI2_WARNING)
    loud = Finding("whatever", "warning", "something reworded entirely")
    assert issue_of(quiet, "fit").severity == "info" and issue_of(loud, "fit").severity == "warning"
    assert status_of([issue_of(quiet, "fit")]) == "fitted"
    assert status_of([issue_of(loud, "fit")]) == "fitted_with_warnings"
    assert issue_of(CHI2_FINDING, "fit").terminal == "chi²/dof = 40 (errors ×6.3)"
    with pytest.raises(ValueError, match="severity"):
        Finding("x", "severe", "m")


@pytest.mark.parametrize(
    ("cell", "measured", "kept", "severity", "short"),
    [
        ("transient", True, True, None, None),
        ("transient;buoyancy", True, True, "info", None),
        ("few_frames;frames_dropped", True, True, "info", None),
        ("few_frames;low_contrast", True, True, "warning", "9000 rpm flagged low_contrast"),
        (
            "transient;saturated",
            True,
            False,
            "warning",
            "9000 rpm left out (saturated): part of the bead at the sensor's ceiling: lower the"
            " exposure, the gain or the excitation light",
        ),
        ("", False, False, "warning", "9000 rpm left out (no steady frame)"),
    ],
)
def test_speed_warnings(cell, measured, kept, severity, short):
    keep, issue = speed_issues("9000 rpm (B1_9000rpm)", 9000.0, cell, measured=measured)
    assert keep is kept
    assert (issue.severity if issue else None) == severity
    if short is not None:
        assert issue.short == short


def test_a_drops_speed_warnings_are_the_beads_words():
    """The drop's speeds are said by the bead's speed_issues (its flags, "no Γ", "used")."""
    from sdt_pipeline import flags
    from sdt_pipeline.drop import finish

    measurements = pd.DataFrame(
        {
            "recording": ["D1_5000rpm", "D1_7000rpm", "D1_9000rpm", "D1_11000rpm"],
            "rpm": [5000.0, 7000.0, 9000.0, 11000.0],
            "Gamma_mN_m": [1.5, float("nan"), 1.5, 1.5],
            "flags": ["transient;not_equilibrated", "", "saturated", "transient"],
        }
    )
    issues = finish._speed_issues(measurements)
    assert [(i.text, i.severity, i.short) for i in issues] == [
        ("5000 rpm (D1_5000rpm): not used (not_equilibrated)", "warning",
         "5000 rpm left out (not_equilibrated)"),
        ("7000 rpm (D1_7000rpm): no Γ measured, not used", "warning", "7000 rpm left out (no Γ)"),
        ("9000 rpm (D1_9000rpm): flagged saturated", "warning", "9000 rpm flagged saturated"),
    ]  # fmt: skip
    drop = {"excluded": flags.DROP_EXCLUDED_FLAGS, "missing": "no Γ", "verb": "used"}
    for row, issue in zip(measurements.iloc[:3].itertuples(), issues, strict=True):
        label = f"{row.rpm:g} rpm ({row.recording})"
        measured = row.Gamma_mN_m == row.Gamma_mN_m
        assert speed_issues(label, row.rpm, row.flags, measured=measured, **drop)[1] == issue
    # saturated leaves a bead's speed out, not a drop's (its core may saturate)
    assert speed_issues("9000 rpm", 9000.0, "saturated", measured=True)[0] is False


def test_status_follows_the_worth_changing_warnings():
    assert status_of([]) == "fitted"
    assert status_of([Issue("x", "info")]) == "fitted"
    assert status_of([Issue("x", "info"), Issue("y", "warning")]) == "fitted_with_warnings"


def test_too_few_speeds_names_the_cause():
    measurements = pd.DataFrame(
        {
            "recording": ["a", "b", "c"],
            "rpm": [6000.0, 9000.0, 12000.0],
            "aspect_ratio": [1.5, 2.0, 2.5],
            "flags": ["", "saturated", "saturated"],
        }
    )
    to_fit, issues = bead_module.speeds_to_fit(measurements)
    why = bead_module._too_few_speeds(to_fit, measurements, issues)
    assert why.startswith("1 of 3 speed(s) can be fitted")
    assert "9000 rpm left out (saturated): part of the bead" in why
    assert "12000 rpm left out (saturated): part of the bead" in why and "exposure" in why
    # none left: no method can fit them, so no count of what a method needs, only why
    measurements["flags"] = "saturated"
    to_fit, issues = bead_module.speeds_to_fit(measurements)
    why = bead_module._too_few_speeds(to_fit, measurements, issues)
    assert why.startswith("0 of 3 speed(s) can be fitted: 6000 rpm left out (saturated)")
    assert "needs at least" not in why


def test_readme_lists_every_status_and_flag():
    readme = (ROOT / "README.md").read_text()
    for status, meaning in pipeline.STATUSES.items():
        assert f"| `{status}` | {meaning} |" in readme
    start = readme.index("<!-- flags:")
    table = readme[readme.index("\n", start) + 1 : readme.index("<!-- end of flags -->")]
    assert table == flags_markdown(), "regenerate the README's table with flags_markdown()"


def test_sample_beads_stay_plain_fitted(full_run):
    code, out = full_run
    assert code == 0
    summary = pd.read_csv(out / "summary.csv")
    assert (summary["status"] == "fitted").all(), summary["message"].tolist()
    assert summary["run_id"].nunique() == 1
    for name in summary["bead"]:
        fit = json.loads((out / name / "fit.json").read_text())
        assert fit["status"] == "fitted"
        assert all(w["severity"] == "info" for w in fit["sample_warnings"])
        assert fit["run"]["id"] == summary["run_id"][0]


@pytest.fixture
def copied_run(full_run, tmp_path) -> Path:
    """A copy of the sample run's folder: its recordings are cached, its fits are redone when
    the options change (here --no-fem, --overlays none)."""
    copy = tmp_path / "results"
    shutil.copytree(full_run[1], copy)
    return copy


def _scaled_chi2_fit(monkeypatch, bead_name: str) -> None:
    """Make the fit of ``bead_name`` carry a chi² warning (errors scaled ×6.3)."""
    real = bead_module._fit

    def fit(bead, to_fit, r0, options, *args, **kwargs):
        result = real(bead, to_fit, r0, options, *args, **kwargs)
        if bead.name != bead_name:
            return result
        return dataclasses.replace(
            result,
            findings=(*result.findings, CHI2_FINDING),
            reduced_chi2=40.0,
            stat_error_scale=6.32,
        )

    monkeypatch.setattr(bead_module, "_fit", fit)


FAST = ["--no-fem", "--overlays", "none", "--quiet"]


def test_a_warned_bead_says_so_everywhere(sample, copied_run, monkeypatch, capsys):
    _scaled_chi2_fit(monkeypatch, "B1")
    assert analyze.main([str(sample), "--out", str(copied_run), *FAST]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("B1:"))
    assert re.fullmatch(
        r"B1: fitted_with_warnings: G0 = \S+ ± \S+ Pa, Gamma = \S+ ± \S+ mN/m; "
        r"1 warning: chi²/dof = 40 \(errors ×6\.3\); report: \S+report\.html",
        line,
    ), line
    assert next(x for x in out.splitlines() if x.startswith("B2:")).startswith("B2: fitted: ")
    summary = pd.read_csv(copied_run / "summary.csv").set_index("bead")
    assert summary.loc["B1", "status"] == "fitted_with_warnings"
    assert CHI2_WARNING in summary.loc["B1", "message"]
    fit = json.loads((copied_run / "B1" / "fit.json").read_text())
    assert fit["status"] == "fitted_with_warnings"
    last = fit["sample_warnings"][-1]
    assert {"text": CHI2_WARNING, "severity": "warning"}.items() <= last.items()
    page = (copied_run / "B1" / "report.html").read_text()
    assert "<b>fitted with warnings</b>: chi²/dof = 40 (errors ×6.3)" in page
    # --strict: exit 1 and why; the recorded outcome is reused with its status
    assert analyze.main([str(sample), "--out", str(copied_run), *FAST, "--strict"]) == 1
    assert "--strict: 1 sample(s) fitted_with_warnings" in capsys.readouterr().err


def test_strict_passes_plain_fitted_beads(sample, copied_run, capsys):
    argv = [str(sample), "--out", str(copied_run), "--quiet", "--strict"]
    assert analyze.main(argv) == 0  # the recorded fits, reused
    assert "--strict" not in capsys.readouterr().err


def test_a_failed_check_fails_the_bead_with_its_message(sample, copied_run, monkeypatch, capsys):
    message = "[sample] R0_um = 1600 µm but the bead's volume gives R0 = 800.0 µm"
    finding = Finding("R0", "failure", message)

    def check_bead(frames_df, rpm_df, experiment, r0):
        return [finding] if frames_df["recording"].iloc[0].startswith("B2") else []

    monkeypatch.setattr(bead_module.checks, "check_bead", check_bead)
    assert analyze.main([str(sample), "--out", str(copied_run), *FAST]) == 1
    err = capsys.readouterr().err
    assert err.count(message) == 1 and f"B2: failed: {message}" in err
    summary = pd.read_csv(copied_run / "summary.csv").set_index("bead")
    assert summary.loc["B2", "status"] == "failed" and summary.loc["B1", "status"] == "fitted"
    # the failed bead keeps none of the earlier run's fit
    assert not (copied_run / "B2" / "fit.json").exists()
    assert not list((copied_run / "B2" / "overlays").glob("*.png"))
    assert (copied_run / "B2" / "measurements.csv").is_file()


def test_fit_json_keeps_the_old_warnings_name_for_one_release(full_run):
    """fit.json's ``sample_warnings`` is also written as ``bead_warnings``, the 0.1 name."""
    _, out = full_run
    for name in ("B1", "D1"):
        fit = json.loads((out / name / "fit.json").read_text())
        assert fit["sample_warnings"] == fit["bead_warnings"]
