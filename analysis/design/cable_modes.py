"""One cable's small vibrations: Irvine's linear theory against the plant's lumped-mass chain.

Theory (:func:`irvine_modes`): the linear theory of a flat-sag elastic cable between two fixed
points (Irvine and Caughey 1974, "The linear theory of free vibrations of a suspended cable",
Proc. R. Soc. Lond. A 341; Irvine, *Cable Structures*, 1981, ch. 3), in Irvine's inclined-cable
form (Irvine 1978, "Free vibrations of inclined cables", J. Struct. Div. ASCE 104): in the frame
of the chord (length L, inclination theta) the cable is a horizontal one with weight per length
m g cos(theta) and tension T = H / cos(theta) (H the horizontal tension component, constant along
the cable; T is the tension where the profile is parallel to the chord, at midspan). With the
reference frequency w0 = sqrt(T/m) / L:

- out of plane (normal to the vertical plane through the chord): w_n = n pi w0;
- in plane, antisymmetric about midspan (no additional tension): w_n = 2 n pi w0;
- in plane, symmetric: w = beta w0 with beta the roots of
  tan(beta/2) = beta/2 - (4/lambda^2) (beta/2)^3,
  lambda^2 = (m g cos(theta) L / T)^2 L / (T L_e / EA), L_e = L (1 + 8 (d/L)^2),
  d = m g cos(theta) L^2 / (8 T) (the sag measured normal to the chord).

The k-th symmetric root lies in beta/2 in ((2k-1) pi/2, (2k+1) pi/2) (the left side is strictly
increasing there), from (2k-1) pi (taut string, lambda^2 -> 0) to the roots of tan x = x
(inextensible, lambda^2 -> oo). It crosses the k-th antisymmetric mode, 2 k pi, at
lambda^2 = 4 k^2 pi^2 (the first crossover at 4 pi^2). The theory neglects the tension's change
along an inclined cable (m g L sin(theta)) and terms of order (d/L)^2; Triantafyllou (1984,
"The dynamics of taut inclined cables", Q. J. Mech. Appl. Math. 37) showed that the former turns
the crossover of an inclined cable into an avoided crossing of mixed modes.

Plant (:func:`clamped_cable_modes`): the FMU's Model Exchange linearization about its initial
static equilibrium (:func:`analysis.design.linearize.linearize_plant`), with the platform and the
drives clamped: the rows and columns of one cable's interior nodes. Their position block
d(node acceleration)/d(node position) is the chain between its pulley A_i and the fixed platform
point under the equilibrium's tensions (the segment damping acts through the velocities only, so
the frequencies are the undamped ones whatever ``cable.c``). Node masses are equal (rho l_s), so
the block is symmetric and its eigenvectors are the mode shapes, classified by where they move.

``python -m analysis.design.cable_modes`` prints theory, plant and error per family, mode and
node count over :data:`CASES` (taut through the crossover to deep sag, both densities), then the
node count that gets the first three modes of every family within 1 % and the chain's observed
convergence order (about 2 min).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from analysis.design.linearize import linearize_plant
from cosim.engine.fmu_slave import FmuSlave
from fmus import plant_fmu
from fmus.table import load_table

__all__ = ["CASES", "DENSITIES", "FAMILIES", "Case", "ChainModes", "IrvineModes",
           "clamped_cable_modes", "convergence_order", "errors", "irvine_modes", "mode_table",
           "nodes_within", "summary", "symmetric_roots"]

_TABLE = load_table().by_name()
CABLES = load_table().dims["i"]
G = float(_TABLE["g"].start)
#: Table 1's cable density as printed and a tenth of it (a 3 mm steel rope; DESIGN.md section 6)
DENSITIES = (float(_TABLE["cable.rho"].start), float(_TABLE["cable.rho"].start) / 10)
FAMILIES = ("symmetric", "antisymmetric", "out_of_plane")
CROSSOVER = 4 * np.pi**2  # lambda^2 where the first symmetric mode passes the antisymmetric


def symmetric_roots(lambda2: float, n: int = 3) -> np.ndarray:
    """The first ``n`` roots beta of tan(beta/2) = beta/2 - (4/lambda^2) (beta/2)^3.

    Solved as lambda^2 sin x - (lambda^2 x - 4 x^3) cos x = 0 (x = beta/2, the equation times
    lambda^2 cos x), which is smooth in lambda^2 down to the taut string (lambda^2 = 0:
    beta = (2k-1) pi); its k-th root is bracketed by x in [(2k-1) pi/2, (2k+1) pi/2], where the
    left side changes sign (it is lambda^2 sin x at both ends).

    Parameters
    ----------
    lambda2 : float
        Irvine's parameter lambda^2 (>= 0).
    n : int
        Number of roots.

    Returns
    -------
    ndarray
        beta_1 < ... < beta_n.
    """
    if lambda2 < 0:
        raise ValueError(f"lambda^2 = {lambda2} must be >= 0")
    k = np.arange(1, n + 1)
    if lambda2 == 0:
        return (2 * k - 1) * np.pi

    def h(x: float) -> float:
        return lambda2 * np.sin(x) - (lambda2 * x - 4 * x**3) * np.cos(x)

    return np.array([2 * brentq(h, (2 * j - 1) * np.pi / 2, (2 * j + 1) * np.pi / 2,
                                xtol=1e-14, rtol=4 * np.finfo(float).eps) for j in k])


@dataclass(frozen=True)
class IrvineModes:
    """Irvine's linear-theory frequencies of one cable (rad/s).

    Attributes
    ----------
    symmetric, antisymmetric, out_of_plane : ndarray
        The first ``n`` angular frequencies of each family (rad/s).
    lambda2 : float
        Irvine's parameter lambda^2.
    sag_ratio : float
        d/L, the sag normal to the chord over the chord length.
    T : float
        Chord tension H / cos(theta) (N).
    w0 : float
        sqrt(T/m) / L (rad/s), the unit of beta.
    """

    symmetric: np.ndarray
    antisymmetric: np.ndarray
    out_of_plane: np.ndarray
    lambda2: float
    sag_ratio: float
    T: float
    w0: float


def irvine_modes(L: float, theta: float, H: float, m: float, EA: float, g: float = G,
                 n: int = 3) -> IrvineModes:
    """Irvine's frequencies of a flat-sag elastic cable between fixed points (module docstring).

    Parameters
    ----------
    L : float
        Chord length (m).
    theta : float
        Inclination of the chord to the horizontal (rad).
    H : float
        Horizontal component of the tension (N).
    m : float
        Mass per unit length (kg/m).
    EA : float
        Axial stiffness (N).
    g : float
        Gravitational acceleration (default the FMU's).
    n : int
        Modes per family.

    Returns
    -------
    IrvineModes
    """
    T = H / np.cos(theta)
    w_load = m * g * np.cos(theta)  # weight per length normal to the chord
    d_ratio = w_load * L / (8 * T)
    L_e = L * (1 + 8 * d_ratio**2)
    lambda2 = (w_load * L / T) ** 2 * L / (T * L_e / EA)
    w0 = np.sqrt(T / m) / L
    k = np.arange(1, n + 1)
    return IrvineModes(symmetric=symmetric_roots(lambda2, n) * w0,
                       antisymmetric=2 * np.pi * k * w0, out_of_plane=np.pi * k * w0,
                       lambda2=float(lambda2), sag_ratio=float(d_ratio), T=float(T),
                       w0=float(w0))


@dataclass(frozen=True)
class ChainModes:
    """Modes of one clamped cable chain of the plant (platform and drives held).

    Attributes
    ----------
    omega : ndarray
        Angular frequencies (rad/s), ascending, all 3 N of them.
    family : list of str
        Per mode, one of :data:`FAMILIES`: out of plane when most of its motion is normal to
        the vertical plane through the chord, else symmetric or antisymmetric by the sign of
        the correlation of its in-plane transverse motion with its mirror image about midspan
        (node j with node N + 1 - j: the nodes are equally spaced along the cable). The
        chain's stretch modes, tens of times higher, are in-plane too: the first few of each
        family are the transverse modes Irvine's theory describes.
    purity : ndarray
        How cleanly each mode is its family (0..1): the out-of-plane share of the motion for
        out-of-plane modes, else the in-plane share times ``|mirror correlation|``.
    shapes : ndarray
        Mode shapes, ``(3 N, N, 3)``: node displacements (unit norm).
    n_nodes : int
        Interior nodes N.
    L, theta, H, m, EA, g : float
        The cable as Irvine's theory sees it: chord (m), inclination (rad), horizontal tension
        from the equilibrium's platform-end segment (N), mass per length of the hanging cable
        (kg/m: rho times unstretched over stretched length), EA (N), gravity.
    rho : float
        Density per unstretched length (kg/m), the FMU's ``cable.rho``.
    T_pulley, T_platform : float
        End tensions of the equilibrium (N), the FMU's outputs.
    """

    omega: np.ndarray
    family: list[str]
    purity: np.ndarray
    shapes: np.ndarray
    n_nodes: int
    L: float
    theta: float
    H: float
    m: float
    EA: float
    g: float
    rho: float
    T_pulley: float
    T_platform: float

    def of(self, family: str, n: int = 3) -> np.ndarray:
        """The first ``n`` angular frequencies of ``family`` (rad/s)."""
        if family not in FAMILIES:
            raise ValueError(f"family {family!r} is none of {FAMILIES}")
        return self.omega[[f == family for f in self.family]][:n]

    def theory(self, n: int = 3) -> IrvineModes:
        """Irvine's frequencies of this cable."""
        return irvine_modes(self.L, self.theta, self.H, self.m, self.EA, self.g, n)


def clamped_cable_modes(parameters: dict | None = None, cable: int = 1, n_nodes: int = 10,
                        fmu: Path | None = None) -> ChainModes:
    """One cable's chain modes from the plant FMU's linearization, platform and drives clamped.

    Parameters
    ----------
    parameters : dict, optional
        FMU start values by name (pose, densities, tension split...); ``N_nodes`` is
        ``n_nodes``.
    cable : int
        Cable index, 1..4.
    n_nodes : int
        Interior nodes (at least 1).
    fmu : Path, optional
        A CablePlatform FMU (default :func:`fmus.plant_fmu` with the table's node slots).

    Returns
    -------
    ChainModes
    """
    if n_nodes < 1:
        raise ValueError(f"n_nodes = {n_nodes}: a chain needs at least one node")
    if not 1 <= cable <= CABLES:
        raise ValueError(f"cable {cable} outside 1..{CABLES}")
    path = Path(fmu) if fmu is not None else plant_fmu()
    lin = linearize_plant(parameters, n_nodes=n_nodes, fmu=path)
    pos = [lin.state_names.index(f"cable[{cable}].node[{j}].r[{k}]")
           for j in range(1, n_nodes + 1) for k in (1, 2, 3)]
    vel = [lin.state_names.index(f"cable[{cable}].node[{j}].v[{k}]")
           for j in range(1, n_nodes + 1) for k in (1, 2, 3)]
    K = -lin.A[np.ix_(vel, pos)]  # stiffness over node mass
    w2, vec = np.linalg.eigh(0.5 * (K + K.T))  # symmetric up to the differencing's round-off
    shapes = vec.T.reshape(-1, n_nodes, 3)

    with FmuSlave(path, name="cable-modes", interface="me") as slave:
        slave.set(lin.parameters)
        slave.initialize(0.0)
        A = np.array(slave.get([f"pulley[{cable}].r[{k}]" for k in (1, 2, 3)]), dtype=float)
        P = np.array(slave.get([f"platform.r[{k}]" for k in (1, 2, 3)]), dtype=float)
        L0, EA, rho, g, T_pulley, T_platform = (float(v) for v in slave.get(
            [f"cable[{cable}].L0", "cable.EA", "cable.rho", "g", f"cable[{cable}].T_pulley",
             f"cable[{cable}].T_platform"]))
    # H: the horizontal force of the platform-end segment (the same in every segment at rest)
    seg = np.diff(np.vstack([A, lin.x0[pos].reshape(-1, 3), P]), axis=0)
    lengths, ls = np.linalg.norm(seg, axis=1), L0 / (n_nodes + 1)
    H = EA * (lengths[-1] - ls) / ls * np.hypot(*seg[-1, :2]) / lengths[-1]
    # the theory's m is per length of the hanging (stretched) cable: rho / (1 + strain), which
    # at Table 1's EA and a taut cable's tension moves the frequencies by up to 1 %
    m = rho * L0 / lengths.sum()

    chord = P - A
    e_c = chord / np.linalg.norm(chord)
    e_o = np.cross([0.0, 0.0, 1.0], e_c)
    e_o /= np.linalg.norm(e_o)  # horizontal, normal to the vertical plane through the chord
    e_t = np.cross(e_o, e_c)  # in plane, normal to the chord
    out = np.sum((shapes @ e_o) ** 2, axis=1)
    w = shapes @ e_t
    mirror = np.sum(w * w[:, ::-1], axis=1) / np.maximum(np.sum(w * w, axis=1), 1e-300)
    family = ["out_of_plane" if o > 0.5 else "symmetric" if c > 0 else "antisymmetric"
              for o, c in zip(out, mirror, strict=True)]
    purity = np.where(out > 0.5, out, (1 - out) * np.abs(mirror))
    return ChainModes(omega=np.sqrt(np.maximum(w2, 0.0)), family=family, purity=purity,
                      shapes=shapes, n_nodes=n_nodes, L=float(np.linalg.norm(chord)),
                      theta=float(np.arcsin(abs(e_c[2]))), H=float(H), m=float(m), EA=EA, g=g,
                      rho=rho, T_pulley=T_pulley, T_platform=T_platform)


@dataclass(frozen=True)
class Case:
    """One cable of the plant at rest, as a test of Irvine's theory.

    Attributes
    ----------
    parameters : dict
        FMU start values (``N_nodes`` is set per run).
    cable : int
        The cable, 1..4.
    description : str
        What the case is for.
    """

    parameters: dict
    cable: int = 1
    description: str = ""


def _near_horizontal(rho: float, height: float, platform_mass: float) -> dict:
    """The platform just off the middle of the pulleys' rectangle, ``height`` below them.

    Cable 1 then runs 25 m nearly level (it is Irvine's classic horizontal cable as the platform
    rises), and the platform's mass and height set its tension: its weight is carried by the
    chords' small inclination. The drives' and tensions' limits are lifted (the drives are
    clamped, and the taut cases pull more than the Table 1 motors hold); they only decide
    which equilibria the FMU accepts, not the dynamics.
    """
    pulley = _TABLE["pulley[1].r[3]"].start
    x, y = (0.5 * (_TABLE[f"pulley[1].r[{k}]"].start + _TABLE[f"pulley[3].r[{k}]"].start)
            for k in (1, 2))
    # off the centre: there the pose lies on the diagonals, the edges of the hull's triangles
    return {"cable.rho": rho, "platform.m": platform_mass, "platform.r_start[1]": x,
            "platform.r_start[2]": y - 0.5, "platform.r_start[3]": pulley - height,
            "cable.T_max": 1e5, **{f"motor[{i}].tau_max": 1e3 for i in range(1, 5)}}


_HEAVY, _LIGHT = DENSITIES
_PLATFORM = float(_TABLE["platform.m"].start)
_E = float(_TABLE["cable.E"].start)
#: The sweep of sag ratios, taut (lambda^2 << 4 pi^2) through the crossover to deep sag, at both
#: densities. The crossover cases' platform masses (and E) put lambda^2 within 1 % of 4 pi^2: at
#: Table 1's density a stiffer cable gets there with the chord at 4.6 deg instead of 9 deg.
CASES: dict[str, Case] = {
    "taut, 0.456": Case(_near_horizontal(_HEAVY, 1.0, _PLATFORM), 1,
                        "1 m below the pulleys, Table 1 platform: lambda^2 = 0.09"),
    "taut, 0.0456": Case(_near_horizontal(_LIGHT, 1.0, _PLATFORM), 1,
                         "1 m below the pulleys, Table 1 platform: lambda^2 = 0.005"),
    "crossover, 0.456": Case({**_near_horizontal(_HEAVY, 2.0, 1.0), "cable.E": 6.88 * _E}, 1,
                             "2 m below the pulleys, 1 kg platform, 6.88 E: lambda^2 = 4 pi^2"),
    "crossover inclined, 0.456": Case(_near_horizontal(_HEAVY, 4.0, 1.79), 1,
                                      "4 m below the pulleys, 1.79 kg platform: lambda^2 = "
                                      "4 pi^2 at 9 deg"),
    "crossover, 0.0456": Case(_near_horizontal(_LIGHT, 3.0, 1.744), 1,
                              "3 m below the pulleys, 1.744 kg platform: lambda^2 = 4 pi^2"),
    "deep, 0.456": Case(_near_horizontal(_HEAVY, 7.0, 1.0), 1,
                        "7 m below the pulleys, 1 kg platform: lambda^2 = 200, sag 1:16"),
    "deep, 0.0456": Case(_near_horizontal(_LIGHT, 4.0, 1.0), 1,
                         "4 m below the pulleys, 1 kg platform: lambda^2 = 170, sag 1:38"),
    "Table 1 p1, 0.456": Case({"cable.rho": _HEAVY}, 3,
                              "the paper's p1, its longest cable: sag 1:6.5, 28 deg"),
    "Table 1 p1, 0.0456": Case({"cable.rho": _LIGHT}, 3,
                               "the paper's p1, its longest cable: sag 1:35, 28 deg"),
}


def errors(modes: ChainModes, n: int = 3) -> dict[str, np.ndarray]:
    """Relative error plant / theory - 1 of the first ``n`` modes per family."""
    th = modes.theory(n)
    out = {}
    for fam in FAMILIES:
        plant = modes.of(fam, n)
        out[fam] = plant / getattr(th, fam)[:plant.size] - 1
    return out


def nodes_within(case: Case, tol: float = 0.01, n: int = 3,
                 counts: Sequence[int] = tuple(range(10, 51)),
                 fmu: Path | None = None) -> int | None:
    """The smallest node count of ``counts`` from which on (through the last count) the first
    ``n`` modes of every family are within ``tol`` of Irvine's, or None."""
    ok = [max(np.abs(e).max() for e in errors(clamped_cable_modes(
        case.parameters, case.cable, N, fmu), n).values()) <= tol for N in counts]
    for k in range(len(counts)):
        if all(ok[k:]):
            return counts[k]
    return None


def convergence_order(counts: Sequence[int], error: Sequence[float]) -> float:
    """Observed order p of ``error ~ (N + 1)^-p``: least squares of ``log |error|`` on
    log(N + 1) (N + 1 segments of length l_s: the chain's mesh size)."""
    x, y = np.log(np.asarray(counts, dtype=float) + 1), np.log(np.abs(error))
    return float(-np.polyfit(x, y, 1)[0])


def mode_table(cases: dict[str, Case], node_counts: Sequence[int], n: int = 3,
               fmu: Path | None = None) -> str:
    """A text table of theory, plant and error per case, family, mode and node count.

    Theory is evaluated for each node count's own equilibrium (the statics of the chain with
    that many nodes; its H changes by less than 0.1 % over 5..50 nodes).

    Parameters
    ----------
    cases : dict
        Case name -> :class:`Case`.
    node_counts : sequence of int
        Interior node counts N, one column pair (plant, error) each.
    n : int
        Modes per family.
    fmu : Path, optional
        As :func:`clamped_cable_modes`.

    Returns
    -------
    str
    """
    lines = []
    for name, case in cases.items():
        modes = [clamped_cable_modes(case.parameters, case.cable, N, fmu) for N in node_counts]
        c, th = modes[-1], modes[-1].theory(n)
        lines.append(f"{name} (cable {case.cable}; {case.description}): L = {c.L:.2f} m, "
                     f"theta = {np.degrees(c.theta):.1f} deg, H = {c.H:.1f} N, lambda^2 = "
                     f"{th.lambda2:.3g}, d/L = {th.sag_ratio:.3g}, tension change along the "
                     f"cable m g L sin(theta) / T = {c.m * c.g * c.L * np.sin(c.theta) / th.T:.1%}")
        lines.append(f"  {'family':<14}{'k':>2}{'theory':>9}" + "".join(
            f"{f'N={N}':>10}{'err':>8}" for N in node_counts) + f"{'purity':>8}   (rad/s)")
        errs = [errors(mo, n) for mo in modes]
        for fam in FAMILIES:
            pur = c.purity[[f == fam for f in c.family]]
            for k in range(n):
                row = f"  {fam:<14}{k + 1:>2}{getattr(th, fam)[k]:>9.4f}"
                for mo, e in zip(modes, errs, strict=True):
                    p = mo.of(fam, n)
                    row += f"{p[k]:>10.4f}{e[fam][k]:>+8.2%}" if k < p.size else f"{'-':>18}"
                lines.append(row + (f"{pur[k]:>8.3f}" if k < pur.size else ""))
    return "\n".join(lines)


def summary(cases: dict[str, Case], tol: float = 0.01, fmu: Path | None = None) -> str:
    """Per case: the node count for ``tol`` (:func:`nodes_within`) and the chain's three-point
    convergence order per family and mode (10, 20 and 40 segments; theory-free)."""
    lines = []
    for name, case in cases.items():
        found = nodes_within(case, tol, fmu=fmu)
        w = [clamped_cable_modes(case.parameters, case.cable, N, fmu) for N in (9, 19, 39)]
        order = "; ".join(f"{fam} " + ", ".join(f"{p:.2f}" for p in np.log2(
            (w[0].of(fam) - w[1].of(fam)) / (w[1].of(fam) - w[2].of(fam)))) for fam in FAMILIES)
        lines.append(f"{name}: within {tol:.0%} from N = {found if found else 'none (to 50)'}; "
                     f"order {order}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(mode_table(CASES, (10, 20, 41, 50)))
    print(summary(CASES))
