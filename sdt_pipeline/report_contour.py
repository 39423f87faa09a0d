"""The contour fit's lines of a bead's report: each speed alone, the consistency verdict and,
beside it, the d(omega) fit of the same speeds (plain text, appended to the fit's text)."""

from __future__ import annotations

from sdt_pipeline.fit import FitResult

__all__ = ["contour_text"]


def contour_text(result: FitResult) -> str:
    """The contour fit's own lines (empty for the other methods)."""
    c = result.contour
    if result.method != "contour" or not c:
        return ""
    lines = [
        "",
        f"contour fit: {c['n_edge_points']} edge points on {c['n_frames']} frames"
        f" ({c['n_outliers']} left out), residual {c['rms_px']:.3g} px rms, shape misfit"
        f" {max(c['misfit_px_per_speed']):.2g} px",
    ]
    speeds = c.get("speeds", [])
    if speeds:
        lines.append("each speed alone:")
        lines += [
            f"  {r['rpm']:>8.0f} rpm  G0 = {r['G0_Pa']:.4g} Pa ± {100 * r['G0_rel_err']:.2g} %"
            f"   Gamma = {r['Gamma_mN_m']:.4g} mN/m ± {100 * r['Gamma_rel_err']:.2g} %"
            for r in speeds
        ]
        verdict = c.get("consistency", {})
        if "p_value" in verdict:
            lines.append(
                f"  consistency: chi² {verdict['chi2_G0'] + verdict['chi2_Gamma']:.3g} for"
                f" {2 * verdict['dof']} dof, p = {verdict['p_value']:.2g}"
            )
    d_fit = c.get("d_fit")
    if d_fit and "error" not in d_fit:
        lines.append(
            f"d(omega) fit of the same speeds: G0 = {d_fit['G0_Pa']:.4g} ± {d_fit['G0_err_Pa']:.2g}"
            f" Pa, Gamma = {d_fit['Gamma_mN_m']:.4g} ± {d_fit['Gamma_err_mN_m']:.2g} mN/m"
        )
    elif d_fit:
        lines.append(f"d(omega) fit of the same speeds: not fitted ({d_fit['error']})")
    return "\n".join(lines)
