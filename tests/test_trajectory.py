"""Trajectory planners (cosim.robot.trajectory) against independent references.

References: numpy's own polynomial evaluation (polyval / polyder) and linear solver for the
boundary-value polynomials, one-sided limits and central differences for the continuity and the
derivatives of the sampled paths, and the paper's triangle numbers.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

from cosim.robot.trajectory import (
    PLANNERS,
    cubic_coefficients,
    edge_profile,
    paper_triangle,
    plan,
    quintic_coefficients,
    septic_coefficients,
)

N_RANDOM = 200
DT = 1e-3  # the 1 kHz control rate


def random_boundaries(rng: np.random.Generator, n_derivatives: int):
    """``T`` and pairs (value at 0, value at T) for derivatives 0 .. n_derivatives - 1."""
    T = rng.uniform(0.2, 20.0)
    pairs = [rng.uniform(-50, 50, 2)] + [rng.uniform(-5, 5, 2) / 2**k
                                         for k in range(1, n_derivatives)]
    return T, pairs


def check_boundaries(coefficients, T: float, pairs) -> None:
    """S^(k)(0) and S^(k)(T) match the pairs to 1e-9 of the natural magnitude of S^(k)."""
    c = np.array(coefficients, dtype=float)
    for k, (at0, atT) in enumerate(pairs):
        # Natural size of S^(k) on [0, T]: each boundary value j contributes |value| T^(j-k).
        scale = sum(np.abs(p).sum() * T ** (j - k) for j, p in enumerate(pairs))
        dk = P.polyder(c, k) if k else c
        assert abs(P.polyval(0.0, dk) - at0) <= 1e-9 * scale, (k, "t=0")
        assert abs(P.polyval(T, dk) - atT) <= 1e-9 * scale, (k, "t=T")


# --------------------------------------------------------------------------------------------
# Boundary-value polynomials
# --------------------------------------------------------------------------------------------


def test_cubic_boundary_conditions():
    rng = np.random.default_rng(3)
    for _ in range(N_RANDOM):
        T, pairs = random_boundaries(rng, 2)
        (s0, sf), (v0, vf) = pairs
        c = cubic_coefficients(s0, sf, v0, vf, T)
        assert len(c) == 4
        check_boundaries(c, T, pairs)


def test_quintic_boundary_conditions():
    rng = np.random.default_rng(5)
    for _ in range(N_RANDOM):
        T, pairs = random_boundaries(rng, 3)
        (s0, sf), (v0, vf), (a0, af) = pairs
        c = quintic_coefficients(s0, sf, v0, vf, a0, af, T)
        assert len(c) == 6
        check_boundaries(c, T, pairs)


def test_septic_boundary_conditions():
    rng = np.random.default_rng(7)
    for _ in range(N_RANDOM):
        T, pairs = random_boundaries(rng, 4)
        (s0, sf), (v0, vf), (a0, af), (j0, jf) = pairs
        c = septic_coefficients(s0, sf, v0, vf, a0, af, j0, jf, T)
        assert len(c) == 8
        check_boundaries(c, T, pairs)


def eq2_matrix(tf: float) -> np.ndarray:
    """The left-hand side of the paper's eq. (2) with t0 = 0, row by row as printed."""
    t0 = 0.0
    return np.array([
        [1, t0, t0**2, t0**3, t0**4, t0**5],
        [1, tf, tf**2, tf**3, tf**4, tf**5],
        [0, 1, 2 * t0, 3 * t0**2, 4 * t0**3, 5 * t0**4],
        [0, 1, 2 * tf, 3 * tf**2, 4 * tf**3, 5 * tf**4],
        [0, 0, 2, 6 * t0, 12 * t0**2, 20 * t0**3],
        [0, 0, 2, 6 * tf, 12 * tf**2, 20 * tf**3],
    ])


def test_quintic_is_the_solution_of_eq2():
    """Verified by substitution: the closed form equals np.linalg.solve of eq. (2)."""
    rng = np.random.default_rng(11)
    for _ in range(N_RANDOM):
        T, ((s0, sf), (v0, vf), (a0, af)) = random_boundaries(rng, 3)
        reference = np.linalg.solve(eq2_matrix(T), [s0, sf, v0, vf, a0, af])
        ours = np.array(quintic_coefficients(s0, sf, v0, vf, a0, af, T))
        # Compare a_k T^k: all of the size of S on [0, T], so one tolerance fits every k.
        powers = T ** np.arange(6)
        scale = np.abs(reference * powers).max()
        np.testing.assert_allclose(ours * powers, reference * powers, rtol=0, atol=1e-9 * scale)


def test_septic_is_the_solution_of_the_8x8_system():
    rng = np.random.default_rng(13)
    for _ in range(50):
        T, pairs = random_boundaries(rng, 4)
        rows, rhs = [], []
        for k, pair in enumerate(pairs):
            for t, value in zip((0.0, T), pair, strict=True):
                basis = np.eye(8)
                rows.append([P.polyval(t, P.polyder(basis[j], k)) if k else t**j
                             for j in range(8)])
                rhs.append(value)
        reference = np.linalg.solve(np.array(rows), rhs)
        (s0, sf), (v0, vf), (a0, af), (j0, jf) = pairs
        ours = np.array(septic_coefficients(s0, sf, v0, vf, a0, af, j0, jf, T))
        powers = T ** np.arange(8)
        scale = np.abs(reference * powers).max()
        np.testing.assert_allclose(ours * powers, reference * powers, rtol=0, atol=1e-9 * scale)


def test_printed_eq3_does_not_solve_eq2():
    """The paper's printed a4 and a5 (over 2 t_f^3, with these signs) violate eq. (2)."""
    s0, sf, v0, vf, a0, af, tf = 1.0, 7.0, 0.3, -0.2, 0.05, -0.1, 4.0
    a3 = (20 * sf - 20 * s0 - (8 * vf + 12 * v0) * tf - (3 * a0 - af) * tf**2) / (2 * tf**3)
    a4 = (30 * sf - 30 * s0 - (14 * vf + 16 * v0) * tf - (3 * a0 - 2 * af) * tf**2) / (2 * tf**3)
    a5 = (12 * sf - 12 * s0 - (6 * vf + 6 * v0) * tf - (a0 - af) * tf**2) / (2 * tf**3)
    printed = np.array([s0, v0, a0 / 2, a3, a4, a5])
    rhs = np.array([s0, sf, v0, vf, a0, af])
    residual = eq2_matrix(tf) @ printed - rhs
    assert np.abs(residual).max() > 100  # S(tf) misses S_f by hundreds of metres
    ours = np.array(quintic_coefficients(s0, sf, v0, vf, a0, af, tf))
    np.testing.assert_allclose(eq2_matrix(tf) @ ours, rhs, rtol=0, atol=1e-12)
    # Even with t_f = 1 (where the powers cannot matter) the printed signs of a4 and a5 are wrong.
    unit = quintic_coefficients(0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    assert unit[3:] == pytest.approx((10.0, -15.0, 6.0))


def test_coefficients_broadcast_over_arrays():
    rng = np.random.default_rng(17)
    sf, T = rng.uniform(1, 10, 5), rng.uniform(1, 3, 5)
    for func, extra in ((cubic_coefficients, 2), (quintic_coefficients, 4),
                        (septic_coefficients, 6)):
        vector = func(0.0, sf, *([0.0] * extra), T)
        assert all(np.shape(c) == (5,) for c in vector)
        for i in range(5):
            scalar = func(0.0, float(sf[i]), *([0.0] * extra), float(T[i]))
            assert all(isinstance(c, float) for c in scalar)
            np.testing.assert_allclose([c[i] for c in vector], scalar, rtol=1e-15)


@pytest.mark.parametrize("T", [0.0, -1.0, np.nan, np.inf, np.array([1.0, 0.0])])
def test_coefficients_reject_bad_T(T):
    with pytest.raises(ValueError, match="T must be positive"):
        quintic_coefficients(0, 1, 0, 0, 0, 0, T)
    with pytest.raises(ValueError, match="T must be positive"):
        cubic_coefficients(0, 1, 0, 0, T)
    with pytest.raises(ValueError, match="T must be positive"):
        septic_coefficients(0, 1, 0, 0, 0, 0, 0, 0, T)


# --------------------------------------------------------------------------------------------
# Sampled paths on the paper's triangle
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def triangles():
    waypoints, durations = paper_triangle()
    return {method: plan(waypoints, durations, method) for method in PLANNERS}


def boundary_times(trajectory, midpoints: bool = True) -> np.ndarray:
    """Start, corners and end; with the edge midpoints (where parabolic reverses)."""
    ends = np.append(trajectory.t_start, trajectory.duration)
    if not midpoints:
        return ends
    return np.sort(np.concatenate((ends, trajectory.t_start + trajectory.durations / 2)))


def one_sided_limits(trajectory, t_b: float, field: str, h: float = 1e-6):
    """Left and right limits of ``field`` at ``t_b`` by linear extrapolation from two samples
    on each side: the smooth change (~ derivative * h) cancels, the error is O(h^2)."""
    t = np.array([t_b - 2 * h, t_b - h, t_b + h, t_b + 2 * h])
    x = getattr(trajectory.sample(t), field)
    return 2 * x[1] - x[0], 2 * x[2] - x[3]


def jumps(trajectory, field: str, times) -> np.ndarray:
    return np.array([np.linalg.norm(np.subtract(*one_sided_limits(trajectory, t, field)))
                     for t in times])


def triangle_1khz(trajectory):
    n = round(trajectory.duration / DT)
    return trajectory.sample(np.linspace(0.0, trajectory.duration, n + 1))


@pytest.mark.parametrize("method", ["quintic", "septic"])
def test_acceleration_continuous_over_the_triangle(triangles, method):
    trajectory = triangles[method]
    # At every candidate discontinuity (start, corners, end, mid-edges) the limits agree ...
    times = boundary_times(trajectory)
    assert jumps(trajectory, "acceleration", times).max() < 1e-9
    # ... and equal the sampled (right-continuous) value, which is zero at the corners.
    at = trajectory.sample(times).acceleration
    assert np.abs(at[[0, 2, 4, 6]]).max() < 1e-12
    # Everywhere else at 1 kHz no step exceeds what the bounded jerk allows (mean-value
    # theorem): a jump would add its whole size to one step.
    s = triangle_1khz(trajectory)
    steps = np.linalg.norm(np.diff(s.acceleration, axis=0), axis=1)
    bound = np.linalg.norm(s.jerk, axis=1).max() * DT
    assert steps.max() <= 1.001 * bound + 1e-12


@pytest.mark.parametrize("method", ["parabolic", "cubic"])
def test_acceleration_jumps(triangles, method):
    trajectory = triangles[method]
    ends = boundary_times(trajectory, midpoints=False)  # start, two corners, end
    assert jumps(trajectory, "acceleration", ends).min() > 0.1
    mids = trajectory.t_start + trajectory.durations / 2
    mid_jumps = jumps(trajectory, "acceleration", mids)
    if method == "parabolic":
        # Reversal from +4L/T^2 to -4L/T^2: a jump of 8L/T^2 on every edge.
        expected = 8 * trajectory.edge_lengths / trajectory.durations**2
        np.testing.assert_allclose(mid_jumps, expected, rtol=1e-6)
        assert mid_jumps.min() > 0.1
    else:
        assert mid_jumps.max() < 1e-9  # cubic acceleration is linear inside an edge
    # The 1 kHz samples show the jumps too: steps far beyond the jerk bound.
    s = triangle_1khz(trajectory)
    steps = np.linalg.norm(np.diff(s.acceleration, axis=0), axis=1)
    assert steps.max() > 0.1 + np.linalg.norm(s.jerk, axis=1).max() * DT


def test_none_velocity_jumps(triangles):
    trajectory = triangles["none"]
    ends = boundary_times(trajectory, midpoints=False)
    velocity_jumps = jumps(trajectory, "velocity", ends)
    assert velocity_jumps.min() > 0.1
    # From rest to L/T at the start, from L/T to rest at the end.
    speeds = trajectory.average_speeds
    np.testing.assert_allclose(velocity_jumps[[0, -1]], speeds[[0, -1]], rtol=1e-9)
    # Constant speed inside: no acceleration, no velocity jump at mid-edge.
    s = triangle_1khz(trajectory)
    assert np.abs(s.acceleration).max() == 0.0
    mids = trajectory.t_start + trajectory.durations / 2
    assert jumps(trajectory, "velocity", mids).max() < 1e-9


def test_velocity_continuous_except_none(triangles):
    for method in ("parabolic", "cubic", "quintic", "septic"):
        trajectory = triangles[method]
        assert jumps(trajectory, "velocity", boundary_times(trajectory)).max() < 1e-9, method


def test_septic_jerk_continuous_quintic_not(triangles):
    septic, quintic = triangles["septic"], triangles["quintic"]
    assert jumps(septic, "jerk", boundary_times(septic)).max() < 1e-9
    # The quintic's jerk steps at rest-to-rest ends: 60 L/T^3 from or to zero.
    start_jump = jumps(quintic, "jerk", [0.0])[0]
    assert start_jump == pytest.approx(60 * quintic.edge_lengths[0] / quintic.durations[0]**3,
                                       rel=1e-6)


@pytest.mark.parametrize("method", PLANNERS)
def test_rest_and_waypoints(triangles, method):
    trajectory = triangles[method]
    waypoints = trajectory.waypoints
    corners = boundary_times(trajectory, midpoints=False)
    s = trajectory.sample(corners)
    np.testing.assert_allclose(s.position, waypoints, rtol=0, atol=1e-12)
    # Left limits at the corners too (the end of each edge reaches the next waypoint).
    left = trajectory.sample(corners[1:] - 1e-12).position
    np.testing.assert_allclose(left, waypoints[1:], rtol=0, atol=1e-9)
    # Before the start and after the end: at rest at the first / last waypoint.
    outside = trajectory.sample(np.array([-5.0, -1e-9, trajectory.duration, 1e3]))
    np.testing.assert_array_equal(outside.position, waypoints[[0, 0, -1, -1]])
    for field in ("velocity", "acceleration", "jerk"):
        assert not getattr(outside, field).any()
    if method != "none":  # rest-to-rest: zero speed at every waypoint
        assert np.abs(s.velocity).max() < 1e-12


@pytest.mark.parametrize("method", PLANNERS)
def test_derivatives_by_central_differences(triangles, method):
    trajectory = triangles[method]
    h = 1e-5
    t = np.linspace(0.0, trajectory.duration, 4001)
    # Away from the jumps: edge ends and (for parabolic) the mid-edge reversal.
    t = t[np.abs(t[:, None] - boundary_times(trajectory)[None, :]).min(axis=1) > 10 * h]
    s, plus, minus = (trajectory.sample(t + d) for d in (0.0, h, -h))
    for field, derivative in (("position", "velocity"), ("velocity", "acceleration"),
                              ("acceleration", "jerk")):
        numeric = (getattr(plus, field) - getattr(minus, field)) / (2 * h)
        exact = getattr(s, derivative)
        scale = 1.0 + np.abs(exact).max()
        np.testing.assert_allclose(numeric, exact, rtol=0, atol=1e-6 * scale,
                                   err_msg=f"{method}: d({field})/dt")


def test_sample_at_matches_sample(triangles):
    """The scalar path and the vectorised one do the same arithmetic: the same bits (which
    the trajectory slave's prepared samples rely on), the times unsorted or sorted."""
    rng = np.random.default_rng(19)
    t = np.concatenate(([-1.0, -0.0, 0.0, 5.0, 10.0, 12.5, 15.0, 20.0, 25.0, np.inf],
                        rng.uniform(-1, 21, 200)))
    fields = ("position", "velocity", "acceleration", "jerk")
    for trajectory in triangles.values():
        vectorised = trajectory.sample(t)
        in_order = trajectory.sample(np.sort(t))
        rank = np.argsort(np.argsort(t, kind="stable"), kind="stable")
        for field in fields:
            np.testing.assert_array_equal(getattr(in_order, field)[rank].view(np.int64),
                                          getattr(vectorised, field).view(np.int64))
        for k, tk in enumerate(t):
            one = trajectory.sample_at(float(tk))
            assert len(one) == 4
            for got, field in zip(one, fields, strict=True):
                assert got.shape == (3,)
                np.testing.assert_array_equal(got.view(np.int64),
                                              getattr(vectorised, field)[k].view(np.int64))


def test_corner_belongs_to_the_next_edge(triangles):
    trajectory = triangles["none"]
    s = trajectory.sample(np.array([10.0]))
    np.testing.assert_allclose(s.velocity[0],
                               trajectory.average_speeds[1] * trajectory.directions[1])
    assert s.position.shape == s.velocity.shape == s.acceleration.shape == s.jerk.shape == (1, 3)


def test_peak_speed_factors(triangles):
    """Peak / average speed per planner, against the 1 kHz samples (midpoints are on the grid)."""
    factors = {"none": 1.0, "parabolic": 2.0, "cubic": 1.5, "quintic": 1.875,
               "septic": 35 / 16}
    for method, trajectory in triangles.items():
        np.testing.assert_allclose(trajectory.peak_speeds / trajectory.average_speeds,
                                   factors[method], rtol=1e-12)
        s = triangle_1khz(trajectory)
        speed = np.linalg.norm(s.velocity, axis=1)
        edge = np.searchsorted(trajectory.t_start, s.t, side="right") - 1
        sampled = [speed[edge == i].max() for i in range(3)]
        np.testing.assert_allclose(sampled, trajectory.peak_speeds, rtol=1e-9)


def test_paper_triangle_numbers(triangles):
    trajectory = triangles["quintic"]
    lengths, speeds = trajectory.edge_lengths, trajectory.average_speeds
    for i in range(3):
        print(f"edge {i + 1}: {lengths[i]:.4f} m in {trajectory.durations[i]:g} s, "
              f"average {speeds[i]:.4f} m/s, quintic peak {trajectory.peak_speeds[i]:.4f} m/s")
    np.testing.assert_allclose(lengths, [25.50, 11.87, 14.18], rtol=0, atol=0.005)
    # The paper prints 2.55, 4.54 and 2.84 m/s. Edge 2's average is 11.87 m / 5 s = 2.37 m/s,
    # not 4.54; the quintic's peak on that edge is 1.875 * 2.37 = 4.45 m/s (4.54 with two digits
    # swapped?), so the paper's middle value is not an average speed.
    np.testing.assert_allclose(speeds, [2.55, 2.37, 2.84], rtol=0, atol=0.005)
    np.testing.assert_allclose(trajectory.peak_speeds, 1.875 * speeds, rtol=1e-12)
    assert trajectory.duration == 20.0
    np.testing.assert_array_equal(trajectory.t_start, [0.0, 10.0, 15.0])


def test_profile_evaluate_clamps_and_vectorises():
    profile = edge_profile("quintic", 2.0, 4.0)
    s, ds, dds, ddds = profile.evaluate(np.array([-1.0, 0.0, 2.0, 4.0, 5.0]))
    np.testing.assert_allclose(s, [0.0, 0.0, 1.0, 2.0, 2.0], atol=1e-15)
    assert ds[2] == pytest.approx(1.875 * 2.0 / 4.0)
    assert ds[[0, 4]].tolist() == dds[[0, 4]].tolist() == ddds[[0, 4]].tolist() == [0.0, 0.0]
    assert profile.peak_speed == pytest.approx(0.9375)
    for method in PLANNERS:  # 0-d and 2-D times keep their shape
        one = edge_profile(method, 2.0, 4.0)
        assert all(np.shape(x) == () for x in one.evaluate(2.0))
        grid = np.linspace(-1, 5, 12).reshape(3, 4)
        values = one.evaluate(grid)
        assert all(x.shape == (3, 4) for x in values)
        np.testing.assert_array_equal(values[0].ravel(), one.evaluate(grid.ravel())[0])
        np.testing.assert_allclose(one.evaluate_scalar(1.3), [x[()] for x in one.evaluate(1.3)],
                                   rtol=1e-15)


# --------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------

W, D = paper_triangle()


@pytest.mark.parametrize(
    ("waypoints", "durations", "method", "message"),
    [
        (W, [10, 5], "quintic", "durations must have one entry per edge: got 2 for 3 edges"),
        (W, [10, 5, -1], "quintic", "duration of edge 2 is -1.0 s; it must be positive"),
        (W, [10, 0, 5], "quintic", "duration of edge 1 is 0.0 s; it must be positive"),
        (W, [10, np.inf, 5], "quintic", "duration of edge 1 is inf s; it must be finite"),
        (W, [[10, 5, 5]], "quintic", "durations must be a 1-D array: got shape (1, 3)"),
        ([[0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0]], D, "quintic",
         "waypoints 1 and 2 coincide"),
        ([[0, 0, 0], [1, np.nan, 0], [1, 1, 0], [2, 0, 0]], D, "quintic",
         "waypoint 1 is not finite"),
        ([0, 0, 0], [1.0], "quintic", "waypoints must have shape (m+1, 3)"),
        ([[0, 0], [1, 0]], [1.0], "quintic", "waypoints must have shape (m+1, 3)"),
        ([[0, 0, 0]], [], "quintic", "waypoints must have shape (m+1, 3)"),
        (W, D, "quartic",
         "unknown method 'quartic'; valid methods are: none, parabolic, cubic, quintic, septic"),
    ],
)
def test_plan_rejects_bad_input(waypoints, durations, method, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        plan(waypoints, durations, method)


def test_sample_rejects_bad_times(triangles):
    trajectory = triangles["quintic"]
    with pytest.raises(ValueError, match="1-D"):
        trajectory.sample(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="NaN"):
        trajectory.sample(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="NaN"):
        trajectory.sample_at(float("nan"))
