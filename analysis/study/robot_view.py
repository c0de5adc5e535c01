"""A 3D view of the camera robot: masts, pulleys, the sagging cables, the platform and its path,
as a still picture or a GIF animation of a recorded run.

The cable shapes are the plant FMU's own lumped-mass nodes (``cable[i].node[j].r[k]``, node 1
next to the pulley; local variables of the FMU, so they can be recorded like outputs): each
cable is drawn as the polyline pulley -> node 1 .. node N -> platform. The pulleys come from the
robot model (``CameraRobot``, Table 1 from the FMU's variable table); the masts are drawn as
vertical posts from the ground (z = 0) up to each pulley. The platform is a point mass in the
model: all four cables end at its position; the small square drawn around it is only a marker.

Figures are built on ``matplotlib.figure.Figure`` (no pyplot state, any backend); the GIF is
written with Pillow (``matplotlib.animation.PillowWriter``), as ffmpeg may be missing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from cosim.loop import LoopOptions, LoopRun, run_closed_loop
from cosim.loop.plant import Plant
from cosim.robot import CameraRobot
from fmus.table import defaults, load_table

__all__ = ["RobotPose", "animate_run", "draw_robot", "node_variables", "pose_at_rest",
           "poses_from_result", "record_run", "robot_figure", "robot_for"]

CABLES = load_table().dims["i"]
MAX_NODES = load_table().dims["max_nodes"]
PLATFORM_SIZE = 0.8  # m, side of the square marker drawn around the point-mass platform
_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


@dataclass(frozen=True)
class RobotPose:
    """Where everything is at one instant.

    Attributes
    ----------
    pulleys : ndarray (4, 3)
        Cable exit points A_i (m).
    platform : ndarray (3,)
        Platform position X (m); every cable ends here.
    nodes : ndarray (4, N, 3)
        Interior cable nodes (m), node 1 next to the pulley; N may be 0 (straight cables).
    time : float
        Simulation time (s).
    """

    pulleys: np.ndarray
    platform: np.ndarray
    nodes: np.ndarray
    time: float = 0.0

    def __post_init__(self) -> None:
        p, x, n = (np.asarray(a, dtype=float) for a in (self.pulleys, self.platform, self.nodes))
        if p.shape != (CABLES, 3):
            raise ValueError(f"pulleys must have shape ({CABLES}, 3), got {p.shape}")
        if x.shape != (3,):
            raise ValueError(f"platform must be one point (3,), got shape {x.shape}")
        if n.ndim != 3 or n.shape[0] != CABLES or n.shape[2] != 3:
            raise ValueError(f"nodes must have shape ({CABLES}, N, 3), got {n.shape}")
        object.__setattr__(self, "pulleys", p)
        object.__setattr__(self, "platform", x)
        object.__setattr__(self, "nodes", n)

    @property
    def cables(self) -> np.ndarray:
        """(4, N + 2, 3): per cable the drawn polyline pulley, nodes 1..N, platform."""
        ends = np.broadcast_to(self.platform, (CABLES, 1, 3))
        return np.concatenate([self.pulleys[:, None, :], self.nodes, ends], axis=1)

    def sag(self) -> np.ndarray:
        """Largest vertical distance of each cable's nodes below its chord (m), measured as
        the FMU's ``cable[i].sag`` output is (chord parametrised by the horizontal
        projection)."""
        out = np.zeros(CABLES)
        for i in range(CABLES):
            a = self.pulleys[i]
            h = self.platform[:2] - a[:2]
            h2 = float(h @ h)
            if h2 < 1e-12 or self.nodes.shape[1] == 0:
                continue
            t = (self.nodes[i, :, :2] - a[:2]) @ h / h2
            below = a[2] + t * (self.platform[2] - a[2]) - self.nodes[i, :, 2]
            out[i] = max(0.0, float(below.max()))
        return out


def node_variables(n_nodes: int, slave: str | None = "plant") -> list[str]:
    """Names of the node positions of the first ``n_nodes`` nodes of every cable, in the order
    cable, node, axis (``plant.cable[1].node[1].r[1]``, ...); ``slave=None`` gives bare FMU
    names."""
    if not 0 <= int(n_nodes) <= MAX_NODES or int(n_nodes) != n_nodes:
        raise ValueError(f"n_nodes must be an integer in 0..{MAX_NODES}, got {n_nodes!r}")
    prefix = "" if slave is None else f"{slave}."
    return [f"{prefix}cable[{i}].node[{j}].r[{k}]" for i in range(1, CABLES + 1)
            for j in range(1, int(n_nodes) + 1) for k in (1, 2, 3)]


def robot_for(parameters: dict | None = None) -> CameraRobot:
    """The robot (pulleys, Table 1 data) the plant FMU simulates with these parameters."""
    known = set(defaults())
    return CameraRobot.from_fmu_parameters({k: v for k, v in (parameters or {}).items()
                                            if k in known})


def pose_at_rest(parameters: dict | None = None) -> RobotPose:
    """The plant FMU's initial static equilibrium (heavy, sagging cables) as a pose.

    Parameters
    ----------
    parameters : dict, optional
        Plant FMU start values, e.g. ``{"cable.rho": 0.0456, "N_nodes": 10}``; the platform
        sits at ``platform.r_start`` (default the paper's p1).
    """
    params = dict(parameters or {})
    robot = robot_for(params)
    n_nodes = int(params.get("N_nodes", defaults()["N_nodes"]))
    with Plant(params) as plant:
        plant.initialize()
        x = np.array(plant.r.get(), dtype=float)
        nodes = np.array(plant.get(node_variables(n_nodes, slave=None)), dtype=float)
    return RobotPose(robot.pulleys, x, nodes.reshape(CABLES, n_nodes, 3))


def _recorded_nodes(result: np.ndarray, slave: str) -> int:
    names = set(result.dtype.names or ())
    n = 0
    while n < MAX_NODES and f"{slave}.cable[1].node[{n + 1}].r[1]" in names:
        n += 1
    return n


def poses_from_result(result: np.ndarray, robot: CameraRobot | None = None,
                      n_nodes: int | None = None, slave: str = "plant",
                      indices: Sequence[int] | None = None) -> list[RobotPose]:
    """Poses at the rows ``indices`` (default every row) of a recorded run.

    Parameters
    ----------
    result : numpy structured array
        A :class:`cosim.engine.master.Master` result with ``<slave>.platform.r[k]`` and the node
        positions (:func:`node_variables`, as :func:`record_run` records them).
    robot : CameraRobot, optional
        Where the pulleys are (default Table 1).
    n_nodes : int, optional
        Nodes per cable (default: as many as were recorded).
    """
    names = set(result.dtype.names or ())
    platform = [f"{slave}.platform.r[{k}]" for k in (1, 2, 3)]
    missing = [n for n in platform if n not in names]
    if missing:
        raise KeyError(f"the result has no {missing[0]}: record the platform position "
                       f"{platform}")
    found = _recorded_nodes(result, slave)
    n = found if n_nodes is None else int(n_nodes)
    wanted = node_variables(n, slave)
    absent = [v for v in wanted if v not in names]
    if absent:
        raise KeyError(f"the result has no {absent[0]} ({found} nodes per cable recorded, "
                       f"{n} asked for): record node_variables({n}) or use record_run")
    pulleys = (robot or CameraRobot.paper()).pulleys
    rows = range(len(result)) if indices is None else indices
    X = np.stack([result[v] for v in platform], axis=1)
    P = np.stack([result[v] for v in wanted], axis=1) if wanted else np.zeros((len(result), 0))
    P = P.reshape(len(result), CABLES, n, 3)
    t = result["time"] if "time" in names else np.zeros(len(result))
    return [RobotPose(pulleys, X[r], P[r], float(t[r])) for r in rows]


def record_run(opts: LoopOptions, csv_path: str | Path | None = None) -> LoopRun:
    """:func:`cosim.loop.run_closed_loop` that also records the cable node positions (as many
    per cable as ``opts.nodes``).

    A failing run returns what it recorded, with ``.error`` set (as ``run_closed_loop``).
    """
    return run_closed_loop(opts, None if csv_path is None else str(csv_path),
                           extra_record=node_variables(int(opts.nodes)))


def _square(centre: np.ndarray, size: float) -> np.ndarray:
    d = size / 2
    return centre + np.array([[-d, -d, 0.0], [d, -d, 0.0], [d, d, 0.0], [-d, d, 0.0]])


def draw_robot(ax, pose: RobotPose, planned: np.ndarray | None = None,
               actual: np.ndarray | None = None, title: str | None = None) -> dict:
    """Draw ``pose`` into a 3D axes: ground outline, masts, pulleys, cables (with their
    nodes), platform, and optionally the planned (dashed) and actual paths (arrays (n, 3)).

    Returns
    -------
    dict
        The artists: ``"cables"`` (one Line3D per cable, data = :attr:`RobotPose.cables`),
        ``"masts"``, ``"pulleys"``, ``"platform"`` (point), ``"platform_marker"`` (square),
        ``"planned"``, ``"actual"`` (None when not drawn).
    """
    A = pose.pulleys
    lo, hi = A[:, :2].min(axis=0), A[:, :2].max(axis=0)
    ground = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]],
                       [lo[0], lo[1]]])
    ax.plot(ground[:, 0], ground[:, 1], np.zeros(len(ground)), color="0.6", lw=0.8)
    artists: dict = {"masts": [], "cables": []}
    for i in range(CABLES):
        (mast,) = ax.plot([A[i, 0]] * 2, [A[i, 1]] * 2, [0.0, A[i, 2]], color="0.35", lw=3)
        artists["masts"].append(mast)
    artists["pulleys"] = ax.scatter(A[:, 0], A[:, 1], A[:, 2], color="k", s=25, depthshade=False)
    for i, c in enumerate(pose.cables):
        (line,) = ax.plot(c[:, 0], c[:, 1], c[:, 2], color=_COLOURS[i % len(_COLOURS)], lw=1.4,
                          marker="." if pose.nodes.shape[1] else None, ms=3,
                          label=f"cable {i + 1}")
        artists["cables"].append(line)
    X = pose.platform
    marker = Poly3DCollection([_square(X, PLATFORM_SIZE)], facecolor="0.2", edgecolor="k")
    ax.add_collection3d(marker)
    artists["platform_marker"] = marker
    (artists["platform"],) = ax.plot([X[0]], [X[1]], [X[2]], "ks", ms=4)
    artists["planned"] = artists["actual"] = None
    if planned is not None:
        p = np.asarray(planned, dtype=float)
        (artists["planned"],) = ax.plot(p[:, 0], p[:, 1], p[:, 2], "k--", lw=1.2,
                                        label="planned path")
    if actual is not None:
        a = np.asarray(actual, dtype=float)
        (artists["actual"],) = ax.plot(a[:, 0], a[:, 1], a[:, 2], color="m", lw=1.6,
                                       label="actual path")
    top = float(A[:, 2].max())
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(0.0, top)
    ax.set_box_aspect((hi[0] - lo[0], hi[1] - lo[1], top))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    if title:
        ax.set_title(title, fontsize=9)
    return artists


def robot_figure(poses: Sequence[RobotPose], titles: Sequence[str] | None = None,
                 planned: np.ndarray | None = None, actual: np.ndarray | None = None,
                 size: tuple[float, float] = (6.0, 5.0), view: tuple[float, float] = (22, -60)
                 ) -> Figure:
    """One 3D panel per pose, side by side (e.g. the two cable densities at p1)."""
    if not poses:
        raise ValueError("robot_figure needs at least one pose")
    if titles is not None and len(titles) != len(poses):
        raise ValueError(f"{len(titles)} titles for {len(poses)} poses: give one per pose")
    fig = Figure(figsize=(size[0] * len(poses), size[1]))
    for n, pose in enumerate(poses):
        ax = fig.add_subplot(1, len(poses), n + 1, projection="3d")
        draw_robot(ax, pose, planned, actual, None if titles is None else titles[n])
        ax.view_init(*view)
    fig.axes[0].legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    return fig


def _path(result: np.ndarray, pattern: str) -> np.ndarray | None:
    cols = [pattern.format(k) for k in (1, 2, 3)]
    if not all(c in (result.dtype.names or ()) for c in cols):
        return None
    return np.stack([result[c] for c in cols], axis=1)


def animate_run(run: LoopRun | np.ndarray, path: str | Path, frames: int = 40, fps: int = 10,
                dpi: int = 72, robot: CameraRobot | None = None,
                view: tuple[float, float] = (22, -60)) -> Path:
    """Write a GIF of a recorded run: the robot at ``frames`` evenly spaced instants, with the
    planned path (``traj.X_d``, if recorded) and the actual path so far.

    Parameters
    ----------
    run : LoopRun or numpy structured array
        A run recorded with the node positions (:func:`record_run`).
    path : path
        The ``.gif`` to write (parent folders are made).
    frames : int
        Number of frames (at least 2).
    fps : int
        Frames per second of the GIF.

    Returns
    -------
    Path of the GIF.
    """
    result = run.result if isinstance(run, LoopRun) else run
    if robot is None and isinstance(run, LoopRun):
        robot = robot_for(run.options.plant_values())  # the plant's pulleys, wildcards expanded
    if int(frames) != frames or frames < 2:
        raise ValueError(f"frames must be an integer >= 2, got {frames!r}")
    if len(result) < 2:
        raise ValueError(f"the run has {len(result)} recorded row(s); an animation needs 2 or "
                         "more")
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"{path} must end in .gif (Pillow writes GIF; ffmpeg may be missing)")
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = np.unique(np.linspace(0, len(result) - 1, int(frames)).round().astype(int))
    poses = poses_from_result(result, robot, indices=rows)
    actual = _path(result, "plant.platform.r[{}]")
    planned = _path(result, "traj.X_d[{}]")
    fig = Figure(figsize=(6.0, 5.0))
    ax = fig.add_subplot(projection="3d")
    art = draw_robot(ax, poses[0], planned, actual[:1], None)
    ax.view_init(*view)
    label = ax.text2D(0.02, 0.95, "", transform=ax.transAxes)
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(path), dpi):
        for row, pose in zip(rows, poses, strict=True):
            for line, c in zip(art["cables"], pose.cables, strict=True):
                line.set_data_3d(c[:, 0], c[:, 1], c[:, 2])
            X = pose.platform
            art["platform"].set_data_3d([X[0]], [X[1]], [X[2]])
            art["platform_marker"].set_verts([_square(X, PLATFORM_SIZE)])
            trail = actual[:row + 1]
            art["actual"].set_data_3d(trail[:, 0], trail[:, 1], trail[:, 2])
            label.set_text(f"t = {pose.time:5.2f} s")
            writer.grab_frame()
    return path
