"""Independent reference solution of Irvine's elastic catenary.

A single heavy, linearly elastic cable hangs between two fixed points under its own
weight.  End ``a`` is at the origin, end ``b`` at horizontal distance ``span`` and
height ``rise`` relative to ``a``.  With the Lagrangian (unstretched) coordinate ``s``
running from ``a`` (``s = 0``) to ``b`` (``s = L0``), the constant horizontal tension
``H`` and the vertical tension component ``V(s) = V_a + w s`` (positive upward),
Irvine's closed-form solution reads::

    x(s) = H s / EA + (H / w) [asinh(V(s) / H) - asinh(V_a / H)]
    z(s) = w s^2 / (2 EA) + V_a s / EA + (H / w) [sqrt(1 + (V(s)/H)^2) - sqrt(1 + (V_a/H)^2)]

and the closure conditions ``x(L0) = span`` and ``z(L0) = rise`` determine ``(H, V_a)``.

The unknowns are found by a robust nested bracketing scheme (for a fixed ``H`` the
vertical closure is strictly monotone in ``V_a``; the remaining horizontal closure is
then solved for ``log H``), followed by a Newton polish with the analytic Jacobian.
The formulas are evaluated in cancellation-free forms, so the solution also stays
accurate for a nearly weightless cable.  ``w = 0`` (massless, straight, elastic cable)
is handled exactly.

This module is a test reference only: it depends on numpy and scipy alone and shares
no code with the lumped-mass model it is meant to check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

__all__ = ["CatenarySolution", "elastic_catenary", "integrate_cable_ode"]

#: Maximum admissible closure residual, relative to the chord length.
CLOSURE_RTOL: float = 1e-9

_SAG_GRID_POINTS = 2001


# --------------------------------------------------------------------------------------
# Cancellation-free building blocks
# --------------------------------------------------------------------------------------
def _asinh_diff(v: NDArray[np.float64], v_a: float, h: float, ws: NDArray[np.float64]) -> NDArray:
    """Return ``asinh(v/h) - asinh(v_a/h)`` without catastrophic cancellation.

    Parameters
    ----------
    v : ndarray
        Vertical tension component at the evaluation points, ``v = v_a + ws``.
    v_a : float
        Vertical tension component at end a.
    h : float
        Horizontal tension component (> 0).
    ws : ndarray
        Weight of the cable between end a and the evaluation points, ``w s``.

    Returns
    -------
    ndarray
        The difference of the inverse hyperbolic sines.

    Notes
    -----
    For ``v`` and ``v_a`` of equal sign the identity
    ``asinh(b) - asinh(a) = asinh(b sqrt(1+a^2) - a sqrt(1+b^2))`` is used, whose argument
    is rewritten as ``ws (v + v_a) / (v T_a + v_a T)``.  For opposite signs the direct
    difference is exact to rounding (both terms add in magnitude).
    """
    t = np.hypot(h, v)
    t_a = math.hypot(h, v_a)
    same_sign = v * v_a > 0.0
    denom = np.where(same_sign, v * t_a + v_a * t, 1.0)
    stable = np.arcsinh(ws * (v + v_a) / denom)
    direct = np.arcsinh(v / h) - math.asinh(v_a / h)
    return np.where(same_sign, stable, direct)


def _irvine_xz(
    s: NDArray[np.float64], h: float, v_a: float, ea: float, w: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Evaluate Irvine's closed-form coordinates at unstretched arc lengths ``s``.

    Parameters
    ----------
    s : ndarray
        Unstretched arc-length coordinates measured from end a.
    h, v_a : float
        Horizontal tension and vertical tension component at end a.
    ea, w : float
        Axial stiffness and weight per unit unstretched length (``w > 0``).

    Returns
    -------
    x, z : ndarray
        Horizontal and vertical coordinates relative to end a.
    """
    ws = w * s
    v = v_a + ws
    t = np.hypot(h, v)
    t_a = math.hypot(h, v_a)
    x = h * s / ea + (h / w) * _asinh_diff(v, v_a, h, ws)
    # (T - T_a) / w = (V^2 - V_a^2) / (w (T + T_a)) = s (V + V_a) / (T + T_a)
    z = ws * s / (2.0 * ea) + v_a * s / ea + s * (v + v_a) / (t + t_a)
    return x, z


def _closure(h: float, v_a: float, l0: float, ea: float, w: float) -> tuple[float, float]:
    """Return the end-point coordinates ``(x(L0), z(L0))`` for given ``(H, V_a)``."""
    x, z = _irvine_xz(np.array([l0]), h, v_a, ea, w)
    return float(x[0]), float(z[0])


def _jacobian(h: float, v_a: float, l0: float, ea: float, w: float) -> NDArray[np.float64]:
    """Analytic Jacobian of ``(x(L0), z(L0))`` with respect to ``(log H, V_a)``."""
    v_b = v_a + w * l0
    t_a = math.hypot(h, v_a)
    t_b = math.hypot(h, v_b)
    a = float(_asinh_diff(np.array([v_b]), v_a, h, np.array([w * l0]))[0])
    # V_b/T_b - V_a/T_a, cancellation-free for equal signs
    if v_a * v_b > 0.0:
        dsig = w * l0 * h * h * (v_a + v_b) / ((v_b * t_a + v_a * t_b) * t_a * t_b)
    else:
        dsig = v_b / t_b - v_a / t_a
    # 1/T_b - 1/T_a = (T_a - T_b)/(T_a T_b) = -w L0 (V_a + V_b) / ((T_a + T_b) T_a T_b)
    dinv = -w * l0 * (v_a + v_b) / ((t_a + t_b) * t_a * t_b)
    dx_dh = l0 / ea + (a - dsig) / w
    dx_dva = (h / w) * dinv
    # (H/T_b - H/T_a) / w = H dinv / w
    dz_dh = h * dinv / w
    dz_dva = l0 / ea + dsig / w
    return np.array([[h * dx_dh, dx_dva], [h * dz_dh, dz_dva]])


# --------------------------------------------------------------------------------------
# Solution container
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CatenarySolution:
    """Solution of the elastic catenary between end a (origin) and end b.

    Attributes
    ----------
    span, rise, L0, EA, w : float
        Problem data (horizontal span, height of b above a, unstretched length,
        axial stiffness, weight per unit unstretched length).
    H : float
        Horizontal tension component (N), constant along the cable.
    V_a : float
        Vertical tension component at end a (N), positive upward.
    V_b : float
        Vertical tension component at end b (N), ``V_a + w L0``.
    T_a, T_b : float
        Tension magnitudes at ends a and b (N).
    sag : float
        Largest vertical distance of the cable below the straight chord a-b (m).
    lowest_z : float
        Minimum height of the cable relative to end a (m).
    min_tension : float
        Minimum tension along the cable (N).
    closure_residual : float
        Closure residual ``max(|x(L0) - span|, |z(L0) - rise|) / chord``.
    """

    span: float
    rise: float
    L0: float
    EA: float
    w: float
    H: float
    V_a: float
    V_b: float
    T_a: float
    T_b: float
    sag: float
    lowest_z: float
    min_tension: float
    closure_residual: float

    @property
    def chord(self) -> float:
        """Straight-line distance between the two ends (m)."""
        return math.hypot(self.span, self.rise)

    def coordinates(self, s: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the coordinates of the material points at unstretched arc lengths ``s``.

        Parameters
        ----------
        s : array_like
            Unstretched arc-length coordinates in ``[0, L0]`` measured from end a.

        Returns
        -------
        x, z : ndarray
            Horizontal and vertical coordinates relative to end a (m).
        """
        s_arr = np.asarray(s, dtype=float)
        if self.w == 0.0:
            frac = s_arr / self.L0
            return frac * self.span, frac * self.rise
        return _irvine_xz(s_arr, self.H, self.V_a, self.EA, self.w)

    def tension(self, s: ArrayLike) -> NDArray[np.float64]:
        """Return the tension magnitude at unstretched arc lengths ``s``.

        Parameters
        ----------
        s : array_like
            Unstretched arc-length coordinates in ``[0, L0]`` measured from end a.

        Returns
        -------
        ndarray
            ``T(s) = sqrt(H^2 + (V_a + w s)^2)`` (N).
        """
        s_arr = np.asarray(s, dtype=float)
        return np.hypot(self.H, self.V_a + self.w * s_arr)

    def shape(self, n: int = 200) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the deformed shape sampled at ``n`` points equally spaced in ``s``.

        Parameters
        ----------
        n : int, optional
            Number of sample points (>= 2), including both ends.  Default 200.

        Returns
        -------
        x, z : ndarray
            Horizontal and vertical coordinates relative to end a (m).
        """
        if n < 2:
            raise ValueError(f"shape() needs n >= 2 points, got {n}")
        return self.coordinates(np.linspace(0.0, self.L0, n))


# --------------------------------------------------------------------------------------
# Solver
# --------------------------------------------------------------------------------------
def _check_inputs(span: float, rise: float, l0: float, ea: float, w: float) -> None:
    """Validate the problem data, raising ``ValueError`` on bad input."""
    values = {"span": span, "rise": rise, "L0": l0, "EA": ea, "w": w}
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value!r}")
    for name in ("span", "L0", "EA"):
        if values[name] <= 0.0:
            raise ValueError(f"{name} must be > 0, got {values[name]!r}")
    if w < 0.0:
        raise ValueError(f"w must be >= 0, got {w!r}")


def _solve_va(h: float, l0: float, ea: float, w: float, rise: float) -> float:
    """For fixed ``H``, solve the vertical closure ``z(L0) = rise`` for ``V_a``.

    ``z(L0)`` is strictly increasing in ``V_a`` (its derivative is at least ``L0/EA``),
    so the root is unique and can be bracketed by expansion.
    """

    def g(v_a: float) -> float:
        return _closure(h, v_a, l0, ea, w)[1] - rise

    centre = -0.5 * w * l0
    half = max(w * l0, h, 1e-300)
    for _ in range(200):
        lo, hi = centre - half, centre + half
        if g(lo) < 0.0 < g(hi):
            return float(brentq(g, lo, hi, xtol=1e-300, rtol=4.0 * np.finfo(float).eps))
        half *= 2.0
    raise ValueError("could not bracket V_a for the vertical closure")


def _initial_h(span: float, rise: float, l0: float, ea: float, w: float) -> float:
    """Initial guess for ``H`` from the massless-taut and parabolic approximations."""
    chord = math.hypot(span, rise)
    # straight massless elastic cable
    h_taut = ea * max(chord / l0 - 1.0, 0.0) * span / chord
    # inextensible parabola: excess length dL ~ 8 d^2 / (3 c) -> mid-span sag d
    excess = max(l0 - chord, 1e-6 * chord)
    d = math.sqrt(3.0 * chord * excess / 8.0)
    h_par = w * span * chord / (8.0 * d)
    return max(h_taut, h_par, 1e-12 * max(w * l0, ea))


def _solve_weighted(
    span: float, rise: float, l0: float, ea: float, w: float
) -> tuple[float, float]:
    """Solve the closure for ``(H, V_a)`` when ``w > 0``."""

    def f(u: float) -> float:
        h = math.exp(u)
        return _closure(h, _solve_va(h, l0, ea, w, rise), l0, ea, w)[0] - span

    u0 = math.log(_initial_h(span, rise, l0, ea, w))
    lo, hi = u0 - 0.5, u0 + 0.5
    for _ in range(200):
        if f(lo) < 0.0:
            break
        lo -= 1.0
    else:
        raise ValueError("could not bracket H from below (horizontal closure)")
    for _ in range(200):
        if f(hi) > 0.0:
            break
        hi += 1.0
    else:
        raise ValueError("could not bracket H from above (horizontal closure)")
    u = float(brentq(f, lo, hi, xtol=1e-15, rtol=4.0 * np.finfo(float).eps, maxiter=500))
    h = math.exp(u)
    v_a = _solve_va(h, l0, ea, w, rise)

    # Newton polish on the full 2x2 system with the analytic Jacobian.
    target = np.array([span, rise])
    best = (h, v_a, np.max(np.abs(np.array(_closure(h, v_a, l0, ea, w)) - target)))
    for _ in range(20):
        res = np.array(_closure(h, v_a, l0, ea, w)) - target
        err = float(np.max(np.abs(res)))
        if err < best[2]:
            best = (h, v_a, err)
        if err <= 1e-15 * math.hypot(span, rise):
            break
        try:
            du, dva = np.linalg.solve(_jacobian(h, v_a, l0, ea, w), -res)
        except np.linalg.LinAlgError:
            break
        h, v_a = h * math.exp(max(min(du, 0.5), -0.5)), v_a + dva
    return best[0], best[1]


def _sag(
    sol_h: float, v_a: float, span: float, rise: float, l0: float, ea: float, w: float
) -> float:
    """Largest vertical distance of the cable below the chord (grid search + refinement)."""

    def below(s: NDArray[np.float64]) -> NDArray[np.float64]:
        x, z = _irvine_xz(s, sol_h, v_a, ea, w)
        return rise * x / span - z

    s_grid = np.linspace(0.0, l0, _SAG_GRID_POINTS)
    d = below(s_grid)
    i = int(np.argmax(d))
    best = float(d[i])
    if 0 < i < _SAG_GRID_POINTS - 1:
        res = minimize_scalar(
            lambda s: -float(below(np.array([s]))[0]),
            bounds=(s_grid[i - 1], s_grid[i + 1]),
            method="bounded",
            options={"xatol": 1e-12 * l0},
        )
        best = max(best, -float(res.fun))
    return max(best, 0.0)


def elastic_catenary(span: float, rise: float, L0: float, EA: float, w: float) -> CatenarySolution:
    """Solve Irvine's elastic catenary between two fixed points.

    Parameters
    ----------
    span : float
        Horizontal distance from end a (origin) to end b (m), > 0.
    rise : float
        Height of end b above end a (m); may be negative.
    L0 : float
        Unstretched cable length (m), > 0.
    EA : float
        Axial stiffness (N), > 0.
    w : float
        Weight per unit unstretched length (N/m), >= 0.  ``w = 0`` gives the massless,
        straight elastic cable (requires ``L0 <= chord``).

    Returns
    -------
    CatenarySolution
        Tension components, end tensions, sag, lowest point and minimum tension.

    Raises
    ------
    ValueError
        For non-finite or non-physical input, a slack massless cable, or if the
        closure residual of the solution exceeds ``CLOSURE_RTOL`` times the chord.
    """
    span, rise, L0, EA, w = (float(v) for v in (span, rise, L0, EA, w))
    _check_inputs(span, rise, L0, EA, w)
    chord = math.hypot(span, rise)

    if w == 0.0:
        if L0 > chord:
            raise ValueError(
                f"massless cable (w = 0) is slack: L0 = {L0!r} > chord = {chord!r}; "
                "its shape is undetermined"
            )
        t = EA * (chord / L0 - 1.0)
        h, v_a = t * span / chord, t * rise / chord
        return CatenarySolution(
            span=span, rise=rise, L0=L0, EA=EA, w=w, H=h, V_a=v_a, V_b=v_a, T_a=t, T_b=t,
            sag=0.0, lowest_z=min(0.0, rise), min_tension=t, closure_residual=0.0,
        )  # fmt: skip

    try:
        h, v_a = _solve_weighted(span, rise, L0, EA, w)
    except (RuntimeError, ZeroDivisionError, OverflowError) as exc:
        raise ValueError(f"elastic catenary did not converge: {exc}") from exc
    x_end, z_end = _closure(h, v_a, L0, EA, w)
    residual = max(abs(x_end - span), abs(z_end - rise)) / chord
    if not (h > 0.0 and math.isfinite(v_a) and residual < CLOSURE_RTOL):
        raise ValueError(
            f"elastic catenary did not converge: H = {h!r}, V_a = {v_a!r}, "
            f"relative closure residual = {residual:.3e} (limit {CLOSURE_RTOL:.0e})"
        )

    v_b = v_a + w * L0
    t_a, t_b = math.hypot(h, v_a), math.hypot(h, v_b)
    s_low = -v_a / w  # where V(s) = 0: lowest point and minimum tension
    if 0.0 < s_low < L0:
        lowest_z = float(_irvine_xz(np.array([s_low]), h, v_a, EA, w)[1][0])
        min_tension = h
    else:
        lowest_z = min(0.0, rise)
        min_tension = min(t_a, t_b)
    return CatenarySolution(
        span=span, rise=rise, L0=L0, EA=EA, w=w, H=h, V_a=v_a, V_b=v_b, T_a=t_a, T_b=t_b,
        sag=_sag(h, v_a, span, rise, L0, EA, w), lowest_z=min(lowest_z, 0.0, rise),
        min_tension=min_tension, closure_residual=residual,
    )  # fmt: skip


# --------------------------------------------------------------------------------------
# Independent check: direct integration of the cable ODE
# --------------------------------------------------------------------------------------
def integrate_cable_ode(
    H: float, V_a: float, L0: float, EA: float, w: float
) -> tuple[float, float]:
    """Integrate the elastic-cable equilibrium ODE from end a to end b.

    With ``V(s) = V_a + w s`` and ``T(s) = sqrt(H^2 + V(s)^2)`` the stretched tangent is
    ``(1 + T/EA) (H, V) / T``, i.e.::

        dx/ds = H/EA + H/T,    dz/ds = V/EA + V/T

    which is integrated numerically (``solve_ivp``, DOP853) from ``s = 0`` to ``L0``.

    Parameters
    ----------
    H : float
        Horizontal tension component (N), > 0 (may be 0 only if ``V`` never vanishes).
    V_a : float
        Vertical tension component at end a (N), positive upward.
    L0 : float
        Unstretched cable length (m).
    EA : float
        Axial stiffness (N).
    w : float
        Weight per unit unstretched length (N/m).

    Returns
    -------
    x_end, z_end : float
        Coordinates of end b relative to end a (m).
    """

    def rhs(s: float, _y: NDArray[np.float64]) -> list[float]:
        v = V_a + w * s
        t = math.hypot(H, v)
        return [H / EA + H / t, v / EA + v / t]

    sol = solve_ivp(rhs, (0.0, L0), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-13)
    if not sol.success:
        raise ValueError(f"cable ODE integration failed: {sol.message}")
    return float(sol.y[0, -1]), float(sol.y[1, -1])


# --------------------------------------------------------------------------------------
# Self-check
# --------------------------------------------------------------------------------------
def _inextensible_catenary_h(span: float, rise: float, l0: float, w: float) -> float:
    """Horizontal tension of the classical inextensible catenary (``L0 > chord``).

    Solves ``sqrt(L0^2 - rise^2) = (2H/w) sinh(w span / (2H))`` for ``H``.
    """
    target = math.sqrt(l0 * l0 - rise * rise)

    def g(u: float) -> float:  # u = w span / (2H) > 0
        return span * math.sinh(u) / u - target

    u = 1.0
    while g(u) < 0.0:
        u *= 2.0
    u = brentq(g, 1e-12, u, xtol=1e-15)
    return w * span / (2.0 * u)


def _self_check() -> None:
    """Print a few cases and verify the solution against independent limits."""
    w = 0.456 * 9.81
    ea = 2.8e10 * math.pi * (1.5e-3) ** 2
    header = f"{'span':>7} {'rise':>6} {'L0/c':>6} {'H':>12} {'V_a':>12} {'T_a':>12} "
    header += f"{'T_b':>12} {'sag':>9} {'low_z':>9} {'Tmin':>12} {'resid':>9} {'ode_err':>9}"
    print(header)
    worst_ode = 0.0
    for span in (10.0, math.hypot(10.0, 10.0), 25.0, 40.0):
        for rise in (-20.0, -5.0, 5.0, 19.0, 20.0):
            for ratio in (0.99, 0.999, 1.0, 1.02, 1.1, 1.2, 1.3):
                chord = math.hypot(span, rise)
                sol = elastic_catenary(span, rise, ratio * chord, ea, w)
                xe, ze = integrate_cable_ode(sol.H, sol.V_a, sol.L0, ea, w)
                ode_err = max(abs(xe - span), abs(ze - rise))
                worst_ode = max(worst_ode, ode_err)
                assert ode_err < 1e-6, ode_err
                scale = max(abs(sol.V_a), abs(sol.V_b))
                assert abs(sol.V_b - sol.V_a - w * sol.L0) <= 4.0 * np.finfo(float).eps * scale
                if rise in (-5.0, 19.0) and ratio in (0.99, 1.0, 1.02, 1.3):
                    print(
                        f"{span:7.3f} {rise:6.1f} {ratio:6.3f} {sol.H:12.5f} {sol.V_a:12.5f} "
                        f"{sol.T_a:12.5f} {sol.T_b:12.5f} {sol.sag:9.5f} {sol.lowest_z:9.4f} "
                        f"{sol.min_tension:12.5f} {sol.closure_residual:9.1e} {ode_err:9.1e}"
                    )
    print(f"worst ODE end-point mismatch over the grid: {worst_ode:.2e} m")

    # (1) w -> 0 tends to the massless straight elastic cable
    span, rise = 20.0, 10.0
    chord = math.hypot(span, rise)
    l0 = 0.995 * chord
    ref = elastic_catenary(span, rise, l0, ea, 0.0)
    print(f"massless: H = {ref.H:.9f}, T = {ref.T_a:.9f}")
    for wi in (w, 1e-3 * w, 1e-6 * w, 1e-9 * w):
        sol = elastic_catenary(span, rise, l0, ea, wi)
        rel = abs(sol.H - ref.H) / ref.H
        print(f"  w = {wi:9.3e}: H = {sol.H:.9f}, T_a = {sol.T_a:.9f}, |dH|/H = {rel:.2e}")
    assert abs(sol.H - ref.H) / ref.H < 1e-8

    # (2) very large EA: inextensible catenary, arc length of the shape = L0
    for span, rise, ratio in ((math.hypot(10, 10), 19.0, 1.02), (30.0, -8.0, 1.25)):
        chord = math.hypot(span, rise)
        l0 = ratio * chord
        sol = elastic_catenary(span, rise, l0, 1e15, w)
        x, z = sol.shape(200001)
        arc = float(np.sum(np.hypot(np.diff(x), np.diff(z))))
        h_inext = _inextensible_catenary_h(span, rise, l0, w)
        print(
            f"EA=1e15 span={span:.3f} rise={rise}: arc/L0 - 1 = {arc / l0 - 1:.2e}, "
            f"H = {sol.H:.9f}, H_inextensible = {h_inext:.9f}"
        )
        assert abs(arc / l0 - 1.0) < 1e-9
        assert abs(sol.H / h_inext - 1.0) < 1e-8

    # (3) vertical equilibrium of the whole cable
    sol = elastic_catenary(math.hypot(10, 10), 19.0, 1.02 * math.hypot(math.hypot(10, 10), 19.0),
                           ea, w)  # fmt: skip
    print(f"V_b - V_a - w L0 = {sol.V_b - sol.V_a - w * sol.L0:.3e} N")
    print("self-check passed")


if __name__ == "__main__":
    _self_check()
