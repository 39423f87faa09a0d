"""The blurred projected-thickness edge of :mod:`sdt_pipeline.image.edges`' model:
``h(u) = sqrt(u (2ρ − u)) / sqrt(2ρ)`` blurred by a Gaussian and averaged over a pixel, from
tabulated Gaussian moments ``Φ_k`` (:func:`blurred_edge`, with its derivatives)."""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["blurred_edge", "build_tables", "pixel_edge_grid", "pixel_edge_terms"]

# --- the blurred square-root edge --------------------------------------------------------------

# Φ_k(x) = ∫_0^∞ v^k φ(x − v) dv (φ: standard normal density) is tabulated on [X_MIN, X_MAX]:
# by quadrature up to X_SERIES, beyond by its asymptotic series (Gaussian moments, exact there
# to ~1e-6 relative); X_MAX covers the longest profile over the smallest blur, so the fit never
# leaves the table. Below X_MIN, Φ_k < 1e-15.
_X_MIN, _X_SERIES, _X_MAX, _X_STEP = -8.0, 12.0, 300.0, 0.002
# Gauss–Legendre nodes of the tabulation integral (smooth integrand in √v): converged by 48
# (to 1e-9 of 160's, and the same single-precision table the fits read); 64 for a margin, at
# 0.04 s where 160 took 0.09 s of every run's start (tests/test_edge_fit.py checks the table).
_GL_NODES = 64
# Φ_k for k = −1/2 … 7/2: the model uses 1/2, 3/2, 5/2, their derivatives one order lower and
# their pixel averages (antiderivatives) one order higher.
_ORDERS = (-0.5, 0.5, 1.5, 2.5, 3.5)


def _phi_series(k: float, x: np.ndarray) -> np.ndarray:
    """``E[(x + ε)^k]``, ε standard normal, from its moments (asymptotic for large ``x``)."""
    return _phi_series_of(k, x, np.sqrt(x), 1 / (x * x))


def _phi_series_of(k: float, x: np.ndarray, root: np.ndarray, inv2: np.ndarray) -> np.ndarray:
    """:func:`_phi_series` given ``√x`` and ``1/x²`` (shared by the orders; ``k`` is a
    half-integer: ``x^k = √x x^(k − 1/2)``)."""
    c2 = k * (k - 1) / 2
    c4 = c2 * (k - 2) * (k - 3) / 4
    c6 = c4 * (k - 4) * (k - 5) / 6
    power = root * x ** int(k - 0.5) if k > 0 else root / x
    return power * (1 + inv2 * (c2 + inv2 * (c4 + inv2 * c6)))


@functools.cache
def _phi_tables() -> tuple[np.ndarray, dict[float, np.ndarray]]:
    # Every process that measures a frame builds these first: in place, and with the orders'
    # integer powers of w by products (0.36 -> ~0.09 s in a new process).
    x = np.arange(_X_MIN, _X_MAX + _X_STEP / 2, _X_STEP)
    near = x <= _X_SERIES
    xn = x[near]
    nodes, weights = np.polynomial.legendre.leggauss(_GL_NODES)
    # substitute v = w²: ∫ 2 w^(2k+1) φ(x − w²) dw, over the w-range where φ is not negligible
    w_lo = np.sqrt(np.maximum(xn - 9.0, 0.0))[:, None]
    w_hi = np.sqrt(np.maximum(xn + 9.0, 0.0))[:, None]
    jac = 0.5 * (w_hi - w_lo)
    w2 = jac * nodes[None, :]
    w2 += 0.5 * (w_hi + w_lo)
    w2 *= w2
    term = xn[:, None] - w2  # then 2 φ(x − w²) times the quadrature weights
    term *= term
    term *= -0.5
    np.exp(term, out=term)
    term *= weights * (2 / np.sqrt(2 * np.pi))
    far = x[~near]
    root, inv2 = np.sqrt(far), 1 / (far * far)
    tables = {}
    for k in _ORDERS:  # 2k + 1 = 0, 2, 4, 6, 8: one product by w² per order
        tab = np.empty_like(x)
        tab[near] = term.sum(axis=1) * jac[:, 0]
        term *= w2
        tab[~near] = _phi_series_of(k, far, root, inv2)
        tables[k] = tab
    return x, tables


@functools.cache
def _stacked_tables(dtype: str = "float64") -> tuple[np.ndarray, np.ndarray]:
    """Values and slopes (per table step) of all orders, ``(n_orders, n_nodes)``, in ``dtype``
    (the fits run in single precision: ample for 1e-4 px, and half the memory traffic)."""
    _, tables = _phi_tables()
    vals = np.stack([tables[k] for k in _ORDERS])
    slopes = np.diff(vals, axis=1, append=vals[:, -1:])
    return vals.astype(dtype), slopes.astype(dtype)


def _phi_stack(x: np.ndarray, first: int = 0) -> np.ndarray:
    """``Φ_k(x)`` for the orders ``_ORDERS[first:]`` along a new first axis (one shared
    index)."""
    vals, slopes = _stacked_tables("float32" if x.dtype == np.float32 else "float64")
    pos = (np.clip(x, _X_MIN, _X_MAX) - _X_MIN) * (1.0 / _X_STEP)
    i = pos.astype(np.intp)
    # np.take: much faster than fancy indexing for this gather
    out = np.take(vals[first:], i, axis=1)
    out += np.take(slopes[first:], i, axis=1) * (pos - i)  # below X_MIN: the first node, ~0
    far = x > _X_MAX
    if far.any():  # beyond any profile; kept for completeness
        for j, k in enumerate(_ORDERS[first:]):
            out[j][far] = _phi_series(k, x[far])
    return out


def blurred_edge(
    u: np.ndarray,
    sigma: np.ndarray,
    rho: np.ndarray,
    *,
    pixel: float = 0.0,
    derivatives: bool = False,
):
    """The blurred projected-thickness edge ``h(u)`` and optionally ``∂h/∂u``, ``∂h/∂σ``.

    ``h`` is ``sqrt(u (2ρ − u)) / sqrt(2ρ)`` (0 for ``u < 0``) convolved with a Gaussian of
    standard deviation ``sigma`` and averaged over a pixel of width ``pixel`` centred at ``u``,
    to second order in ``u/ρ`` (valid for ``u`` up to ~``ρ/2``). With
    ``Φ_k(x) = ∫_0^∞ v^k φ(x − v) dv``: ``h = Σ γ_k σ^k ⟨Φ_k⟩(u/σ)``, ``γ = 1, −1/(4ρ),
    −1/(32ρ²)`` for ``k = 1/2, 3/2, 5/2``, where the pixel average ``⟨Φ_k⟩`` over ``x ± a``,
    ``a = pixel/(2σ)``, is ``[Φ_(k+1)(x+a) − Φ_(k+1)(x−a)] / (2a (k+1))``.

    Parameters
    ----------
    u : ndarray
        Inward distance from the true edge (px); broadcasts with ``sigma`` and ``rho``.
    sigma : ndarray
        Blur (px), > 0.
    rho : ndarray
        Half-chord of the body along the profile (px), the scale of the thickness's curvature.
    pixel : float, keyword-only
        Width of the pixels along the profile (px); 0 for point samples. For blurs below about a
        pixel, a pixel's average is not a Gaussian blur and must be modelled as such.
    derivatives : bool, keyword-only
        Also return the derivatives with respect to ``u`` and ``sigma``.
    """
    u, sigma, rho = (np.asarray(v) for v in (u, sigma, rho))
    x = np.asarray(u / sigma)
    x = np.broadcast_to(x, np.broadcast_shapes(x.shape, rho.shape))
    gam = ((0.5, 1.0), (1.5, -1.0 / (4 * rho)), (2.5, -1.0 / (32 * rho**2)))
    j = {k: _ORDERS.index(k) for k in _ORDERS}
    if pixel <= 0:
        phi = _phi_stack(x)
        h = sum(g * sigma**k * phi[j[k]] for k, g in gam)
        if not derivatives:
            return h
        # d/du [σ^k Φ_k(u/σ)] = k σ^(k-1) Φ_(k-1);  d/dσ = k σ^(k-1) (Φ_k − x Φ_(k-1))
        dh_du = sum(g * k * sigma ** (k - 1) * phi[j[k - 1]] for k, g in gam)
        dh_ds = sum(g * k * sigma ** (k - 1) * phi[j[k]] for k, g in gam) - x * dh_du
        return h, dh_du, dh_ds
    a = pixel / (2 * sigma)
    # Φ_k for k = 1/2 .. 7/2 at both ends of the pixel, in one gather: ends[i] is Φ_(i + 1/2)
    ends = _phi_stack(np.stack([x + a, x - a]), first=1)
    diff = ends[:, 0] - ends[:, 1]
    inv_2a = 1.0 / (2 * a)
    coef = [g * sigma**k for k, g in gam]
    box = [diff[i + 1] * (inv_2a / (k + 1)) for i, (k, _) in enumerate(gam)]  # ⟨Φ_k⟩
    h = coef[0] * box[0] + coef[1] * box[1] + coef[2] * box[2]
    if not derivatives:
        return h
    inv_sigma = 1.0 / sigma
    d_x = [diff[i] * inv_2a for i in range(3)]  # ∂⟨Φ_k⟩/∂x
    # a ∂⟨Φ_k⟩/∂a = (Φ_k(x+a) + Φ_k(x−a)) / 2 − ⟨Φ_k⟩
    d_s = [
        k * box[i] - x * d_x[i] - (0.5 * (ends[i, 0] + ends[i, 1]) - box[i])
        for i, (k, _) in enumerate(gam)
    ]
    dh_du = (coef[0] * d_x[0] + coef[1] * d_x[1] + coef[2] * d_x[2]) * inv_sigma
    dh_ds = (coef[0] * d_s[0] + coef[1] * d_s[1] + coef[2] * d_s[2]) * inv_sigma
    return h, dh_du, dh_ds


def build_tables() -> None:
    """Build the tables the edge fits read (a process builds them once, at its first fit: a
    worker process builds them while it waits for its first frames)."""
    _node_table()


@functools.cache
def _node_table() -> np.ndarray:
    """All orders' values then slopes at each table node, ``(n_nodes, 2 n_orders)`` float32:
    one gather fetches every order at a point (side by side in memory, not one table each)."""
    vals, slopes = _stacked_tables("float32")
    return np.ascontiguousarray(np.concatenate([vals, slopes]).T)


# The point edge's antiderivative P, H = ∂P/∂u, S = ∂P/∂σ, Q₁, Q₂ (see pixel_edge_grid) are
# Σ_k γ_k σ^(k+s) K_k Φ_(k+o) over k = 1/2, 3/2, 5/2, where γ_k σ^k = √σ g_j (σ/ρ)^j with
# j = k − 1/2, g = 1, −1/4, −1/32. Per combination: the power s, the order shift o, K_k.
_K = np.array([0.5, 1.5, 2.5])
_G = np.array([1.0, -1 / 4, -1 / 32])
_COMBINATIONS = (  # (s, o, K)
    (1, 1, 1 / (_K + 1)),  # P = Σ γ_k σ^(k+1) Φ_(k+1) / (k+1)
    (0, 0, np.ones(3)),  # H = Σ γ_k σ^k Φ_k
    (0, -1, _K),  # S = Σ γ_k k σ^k Φ_(k−1)
    (-1, 0, _K),  # Q₁ = Σ γ_k k σ^(k−1) Φ_k
    (-1, -1, _K * _K),  # Q₂ = Σ γ_k k² σ^(k−1) Φ_(k−1)
)


@functools.cache
def _combination_layout(n_out: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For :func:`_grid_weights`: each term's flat place in the ``(2 n_out, 2 n_orders)``
    weight matrix (values' block, then slopes'), its column among the ``√σ σ^s (σ/ρ)^j``
    (``s = 1, 0, −1``, ``j = 0, 1, 2``, s-major) and its constant ``g_j K_k``."""
    n_orders = len(_ORDERS)
    place, basis, const = [], [], []
    for c, (s, o, k) in enumerate(_COMBINATIONS[:n_out]):
        for j in range(3):  # Φ_(k+o) is _ORDERS[j + 1 + o]
            place.append(c * 2 * n_orders + j + 1 + o)
            basis.append((1 - s) * 3 + j)
            const.append(_G[j] * k[j])
    place = np.array(place)
    # the slopes' block: the same weights, n_out rows and n_orders columns on
    place = np.concatenate([place, place + n_out * 2 * n_orders + n_orders])
    return place, np.tile(basis, 2), np.tile(const, 2)


def _grid_weights(sigma: np.ndarray, rho: np.ndarray, n_out: int) -> np.ndarray:
    """Per profile, the weights of the orders' values (then slopes) in the first ``n_out`` of
    ``P, H, S, Q₁, Q₂`` (see :func:`pixel_edge_grid`), then the same for the slopes:
    ``(M, 2 n_out, 2 n_orders)``, in ``sigma``'s dtype."""
    place, basis, const = _combination_layout(n_out)
    root, z = np.sqrt(sigma), sigma / rho
    powers_s = np.stack([root * sigma, root, root / sigma], axis=1)
    powers_z = np.stack([np.ones_like(z), z, z * z], axis=1)
    terms = (powers_s[:, :, None] * powers_z[:, None, :]).reshape(sigma.size, 9)
    n_cols = 2 * len(_ORDERS)
    w = np.zeros((sigma.size, 2 * n_out * n_cols), dtype=sigma.dtype)
    w[:, place] = terms[:, basis] * const.astype(sigma.dtype)
    return w.reshape(sigma.size, 2 * n_out, n_cols)


def pixel_edge_grid(
    u0: np.ndarray, sigma: np.ndarray, rho: np.ndarray, n: int, *, second: bool = False
) -> np.ndarray:
    """:func:`blurred_edge` (``pixel=1``) and its derivatives on ``n`` adjacent unit pixels of
    each profile, centred at ``u = u0 − j`` (``j = 0 … n−1``).

    The same model as :func:`blurred_edge`, evaluated at the ``n + 1`` pixel boundaries that
    adjacent pixels share: a pixel's average is the difference of the point edge's
    antiderivative ``P`` at its ends, its derivatives those of ``P``'s derivatives:
    ``∂P/∂u = H = Σ γ_k σ^k Φ_k`` and ``∂P/∂σ = S = Σ γ_k k σ^k Φ_(k−1)`` (from
    ``Φ_(k+1)(x) − x Φ_k(x) = k Φ_(k−1)(x)``, by parts: no cancellation between terms); the
    second derivatives are ``∂H/∂u = S/σ``, ``∂H/∂σ = Q₁ − x S/σ`` and
    ``∂S/∂σ = Q₂ − x ∂H/∂σ`` with ``Q₁ = Σ γ_k k σ^(k−1) Φ_k``, ``Q₂ = Σ γ_k k² σ^(k−1)
    Φ_(k−1)`` and ``x = u/σ``.

    Parameters
    ----------
    u0 : ndarray, shape (M,)
        ``u`` at each profile's first pixel (px); its dtype is the result's.
    sigma, rho : ndarray, shape (M,)
        Blur and thickness scale (px), as for :func:`blurred_edge`.
    n : int
        Pixels per profile.
    second : bool, keyword-only
        Also the second derivatives.

    Returns
    -------
    ndarray, shape (M, 3, n) or (M, 6, n)
        ``h, ∂h/∂u, ∂h/∂σ`` and with ``second``, ``∂²h/∂u², ∂²h/∂u∂σ, ∂²h/∂σ²``.
    """
    first, at, x = pixel_edge_terms(u0, sigma, rho, n, second=second)
    if not second:
        return first
    q0 = at[:, 2] * (1 / sigma.astype(u0.dtype))[:, None]  # ∂H/∂u
    q1 = at[:, 3] - x * q0  # ∂H/∂σ
    q = np.stack([q0, q1, at[:, 4] - x * q1], axis=1)
    return np.concatenate([first, q[..., :-1] - q[..., 1:]], axis=1)


def pixel_edge_terms(
    u0: np.ndarray, sigma: np.ndarray, rho: np.ndarray, n: int, *, second: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`pixel_edge_grid`'s first derivatives and what its second ones are made of.

    A fit's sums of residuals times second derivatives need no second derivative of each
    pixel: summed by parts, they are sums over the pixel boundaries of these terms.

    Parameters
    ----------
    u0, sigma, rho, n
        As for :func:`pixel_edge_grid`.
    second : bool, keyword-only
        Also ``Q₁, Q₂`` at the boundaries.

    Returns
    -------
    first : ndarray, shape (M, 3, n)
        ``h, ∂h/∂u, ∂h/∂σ`` of each pixel.
    at : ndarray, shape (M, 3, n + 1) or (M, 5, n + 1)
        ``P, H, S`` and with ``second`` ``Q₁, Q₂`` at the pixel boundaries.
    x : ndarray, shape (M, n + 1)
        The boundaries in blur widths, ``u/σ``.
    """
    dtype = u0.dtype
    sigma, rho = sigma.astype(dtype), rho.astype(dtype)
    edges = (u0 + dtype.type(0.5))[:, None] - np.arange(n + 1, dtype=dtype)[None, :]
    x = edges * (1 / sigma)[:, None]  # the pixel boundaries in blur widths
    pos = (np.clip(x, _X_MIN, _X_MAX) - dtype.type(_X_MIN)) * dtype.type(1.0 / _X_STEP)
    i = pos.astype(np.intp)
    nodes = np.take(_node_table(), i, axis=0)  # (M, n + 1, 2 n_orders)
    far = x > _X_MAX
    if far.any():  # beyond any profile (kept for completeness): the series, as values
        n_orders = len(_ORDERS)
        for j, k in enumerate(_ORDERS):
            nodes[..., j][far] = _phi_series(k, x[far])
            nodes[..., n_orders + j][far] = 0.0
    # combine the orders first, then interpolate (linear in both): (M, n_out, n + 1)
    n_out = 5 if second else 3
    comb = np.matmul(_grid_weights(sigma, rho, n_out), nodes.transpose(0, 2, 1))
    at = comb[:, :n_out] + comb[:, n_out:] * (pos - i)[:, None, :]
    return at[:, :3, :-1] - at[:, :3, 1:], at, x
