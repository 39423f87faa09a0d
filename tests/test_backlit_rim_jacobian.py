"""The rim fit's closed-form Jacobian (``backlit_rim._project_jac``: the columns' derivatives
over the edge, rim width, recovery length and blur, through the variable projection) against
central differences of the projected residuals, with and without the rim's slope, on profiles
of a model away from the parameters (non-zero residuals, so that the projection's second
term counts)."""

from __future__ import annotations

import numpy as np
import pytest

from sdt_pipeline.image import backlit_rim


@pytest.mark.parametrize("ramp", [False, True])
def test_projected_jacobian_matches_central_differences(ramp):
    rng = np.random.default_rng(0)
    t, m = np.arange(-24.0, 15.0), 6
    nl = np.column_stack([rng.uniform(-3, 3, m), rng.uniform(0.2, 4, m),
                          rng.uniform(0.3, 4, m), rng.uniform(0.5, 2, m)])  # fmt: skip
    levels = np.tile([200.0, 40.0, 150.0, 3.0], (m, 1))
    truth = backlit_rim.rim_model(np.column_stack([levels[:, :3], nl + 0.3, levels[:, 3]]), t)
    vals = truth + rng.normal(0, 3, truth.shape)
    wts = np.ones_like(vals)
    wts[:, :5] = 0.0  # samples left out count nowhere
    ks = np.arange(4)
    lev, r, jac = backlit_rim._project_jac(nl, ks, t, vals, wts, ramp)
    ref_lev, ref_r = backlit_rim._project(nl, t, vals, wts, ramp=ramp)
    assert np.allclose(lev, ref_lev) and np.allclose(r, ref_r)
    assert np.abs(r).max() > 1.0  # away from the fit: the residuals' term is tested too
    h = 1e-6
    for k in ks:
        up, down = nl.copy(), nl.copy()
        up[:, k] += h
        down[:, k] -= h
        num = (backlit_rim._project(up, t, vals, wts, ramp=ramp)[1]
               - backlit_rim._project(down, t, vals, wts, ramp=ramp)[1]) / (2 * h)  # fmt: skip
        # the ridge's own dependence on the parameters is left out (relative 1e-9 of the trace)
        assert np.abs(jac[..., k] - num).max() <= 1e-4 * np.abs(num).max(), k
