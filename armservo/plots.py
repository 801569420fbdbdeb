"""Figures of servo runs (PNG, matplotlib Agg, no display), after the paper's Fig. 2, 5, 6 and 7.

Every function takes one or more :class:`~armservo.simulation.SimulationLog` (and the
:class:`~armservo.scenario.Scenario` where the world's truth or the camera is needed), writes one
PNG and returns its path. Figures are drawn on a private :class:`matplotlib.figure.Figure` with
the Agg canvas: no pyplot state, no window, safe to call from a headless process. The pixel size
of each PNG is fixed (``figsize × dpi``, stated in each docstring), never cropped to content.

Units: time [s], image errors [px], camera linear speed [m/s], angular speed [rad/s], joint
velocities [rad/s], pose errors [mm] and [deg].

Like the metrics and the viewer, this module is evaluation tooling (DESIGN §2): it may read the
world's truth; the controller never imports it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from numpy.typing import ArrayLike, NDArray

from armservo.colors import marker_colors
from armservo.fits import TrajectoryFit
from armservo.metrics import CONVERGED_ROTATION, CONVERGED_TRANSLATION, pose_error_modulo_spin
from armservo.simulation import SimulationLog

if TYPE_CHECKING:
    from armservo.scenario import Scenario

FloatArray = NDArray[np.float64]
PathLike = str | Path

__all__ = [
    "HELD_STATUSES",
    "plot_classic_vs_phase",
    "plot_errors_and_velocities",
    "plot_image_trajectories",
    "plot_law_comparison",
    "plot_spin_axes",
]

#: Servo statuses during which the arm is brought to rest instead of servoing (shaded grey).
HELD_STATUSES = frozenset({"hold", "qp_failed", "bad_timestamp", "bad_joints"})
#: Stop-and-go observation phases (shaded blue).
OBSERVING_STATUSES = frozenset({"observing"})

_HOLD_COLOR = "0.80"
_OBSERVE_COLOR = "#cfe3f7"
_LAW_COLORS = {"classic": "tab:red", "paper": "tab:orange", "on_ellipse": "tab:purple",
               "phase": "tab:blue"}
_AXIS_ORDER = ("x", "y", "z", "oblique")
#: Floor of log-scale curves, so that exact zeros stay on the plot.
_LOG_FLOOR = 1e-4


# --------------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------------


def _check_path(path: PathLike) -> Path:
    """The output path, validated before any drawing: a ``.png`` file in an existing folder."""
    p = Path(path)
    if p.suffix.lower() != ".png":
        raise ValueError(f"plot path {str(p)!r} must end in .png")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise FileNotFoundError(f"cannot write plot {str(p)!r}: folder {str(parent)!r} does not exist")
    if not parent.is_dir():
        raise NotADirectoryError(f"cannot write plot {str(p)!r}: {str(parent)!r} is not a folder")
    if p.is_dir():
        raise IsADirectoryError(f"cannot write plot {str(p)!r}: it is a folder")
    return p


def _new_figure(width_in: float, height_in: float, dpi: int) -> Figure:
    if not (isinstance(dpi, int | float) and math.isfinite(dpi) and 10 <= dpi <= 1000):
        raise ValueError(f"dpi must be a number in [10, 1000], got {dpi!r}")
    fig = Figure(figsize=(width_in, height_in), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    try:
        fig.savefig(path, format="png", dpi=fig.dpi)
    except OSError as exc:
        raise OSError(f"cannot write plot {str(path)!r}: {exc.strerror or exc}") from exc
    return path


def _check_log(log: SimulationLog, name: str = "log") -> None:
    if not isinstance(log, SimulationLog):
        raise TypeError(f"{name} must be a SimulationLog, got {type(log).__name__}")
    if len(log.t) == 0:
        raise ValueError(f"{name} is empty (no ticks)")


def _twists(log: SimulationLog) -> FloatArray:
    """(N, 6) commanded camera twists [m/s, rad/s]."""
    return np.array([o.camera_twist for o in log.outputs], dtype=float).reshape(-1, 6)


def _floor(y: ArrayLike) -> FloatArray:
    """Values for a log axis: non-positive -> the floor, NaN kept (a gap)."""
    a = np.asarray(y, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.where(np.isnan(a), np.nan, np.maximum(a, _LOG_FLOOR))


def _spans(t: ArrayLike, status: Sequence[str], which: frozenset[str],
           dt: float) -> list[tuple[float, float]]:
    """Contiguous time intervals [s] during which the status is in ``which`` (a tick lasts dt)."""
    t = np.asarray(t, dtype=float)
    mask = np.array([s in which for s in status], dtype=bool)
    if not mask.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(float(t[a]), float(t[b - 1] + dt)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _shade_status(axes: Sequence[Axes], log: SimulationLog) -> list[Patch]:
    """Shade the held / observing intervals of a run on every axis; legend handles of what was shaded."""
    handles: list[Patch] = []
    for which, color, label in ((HELD_STATUSES, _HOLD_COLOR, "servo holding"),
                                (OBSERVING_STATUSES, _OBSERVE_COLOR, "observing (stop-and-go)")):
        spans = _spans(log.t, log.status, which, log.dt)
        if not spans:
            continue
        if which is HELD_STATUSES:
            why = sorted({o.law_status.value for o in log.outputs if o.status.value in which}
                         - {"ok", "not_run"})
            label += f" ({', '.join(why)})" if why else " (arm to rest)"
        for ax in axes:
            for a, b in spans:
                ax.axvspan(a, b, color=color, alpha=0.6, lw=0, zorder=0)
        handles.append(Patch(facecolor=color, alpha=0.6, label=label))
    return handles


def _law_color(name: str, i: int) -> str:
    return _LAW_COLORS.get(name, f"C{i % 10}")


def _law_label(log: SimulationLog, law: str | None) -> str:
    """' (law: <law>)' for titles: the given name, else ``phase`` if the outputs carry its τ*
    (the other laws' diagnostics do not tell them apart: no guess)."""
    if law is None and any("tau" in o.info for o in reversed(log.outputs)):
        law = "phase"
    return f" (law: {law})" if law else ""


# --------------------------------------------------------------------------------------------------
# Fig. 5c-d: errors and velocities
# --------------------------------------------------------------------------------------------------


def plot_errors_and_velocities(log: SimulationLog, path: PathLike, *, desired_px: ArrayLike | None = None,
                               law: str | None = None, title: str | None = None, dpi: int = 100) -> Path:
    """Image error, camera twist and joint velocities vs time (paper Fig. 5c-d).

    Four stacked panels sharing the time axis [s]:

    1. image error [px], log scale: the servo's RMS residual to the desired points (black) and,
       when ``desired_px`` is given, each marker's feature error ``‖f_i − s*_i‖`` [px] where
       ``f_i`` is the point the law servoes on (``ServoOutput.features_px``);
    2. camera linear velocity ``v_x, v_y, v_z`` and its norm [m/s] (camera frame);
    3. camera angular velocity ``ω_x, ω_y, ω_z`` and its norm [rad/s];
    4. joint velocities ``q̇_i`` [rad/s].

    Intervals where the servo held (statuses in :data:`HELD_STATUSES`) are shaded grey, stop-and-go
    observation phases light blue.

    Args:
        log: a closed-loop run.
        path: output ``.png`` file (its folder must exist).
        desired_px: (k, 2) desired pixels [px], for the per-marker feature errors.
        law: the law's name, for the default title (default: guessed from the diagnostics).
        title: figure title (default: a summary of the run).
        dpi: resolution; the PNG is 10 x 11 in, i.e. 1000 x 1100 px at the default 100 dpi.

    Returns:
        The path written.

    Raises:
        ValueError: empty log, bad ``desired_px`` or a path not ending in ``.png``.
        OSError: the path cannot be written (message names it).
    """
    _check_log(log)
    out = _check_path(path)
    t = log.t
    tw = _twists(log)
    fig = _new_figure(10.0, 11.0, dpi)
    axs = fig.subplots(4, 1, sharex=True)
    status_handles = _shade_status(axs, log)

    ax = axs[0]
    if desired_px is not None:
        des = np.asarray(desired_px, dtype=float)
        feats = np.array([o.features_px for o in log.outputs], dtype=float)
        if des.shape != feats.shape[1:]:
            raise ValueError(f"desired_px must have shape {feats.shape[1:]}, got {des.shape}")
        err = np.linalg.norm(feats - des, axis=2)
        colors = marker_colors(err.shape[1])  # (the viewer's: marker i in one colour)
        for i in range(err.shape[1]):
            ax.plot(t, _floor(err[:, i]), lw=0.9, color=colors[i], alpha=0.8, label=f"marker {i}")
    ax.plot(t, _floor(log.image_error_px), lw=1.6, color="k", label="RMS image error")
    ax.set_yscale("log")
    ax.set_ylabel("image error [px]")
    ax.set_title("feature error (points the law servoes on vs desired points)", fontsize=10)
    ax.legend(handles=[*ax.get_legend_handles_labels()[0], *status_handles], loc="upper right",
              fontsize=8, ncol=2)
    ax.grid(True, which="major", alpha=0.3)

    for ax, sl, names, unit, what in ((axs[1], slice(0, 3), ("v_x", "v_y", "v_z"), "m/s", "linear"),
                                      (axs[2], slice(3, 6), ("ω_x", "ω_y", "ω_z"), "rad/s", "angular")):
        comp = tw[:, sl]
        for j, nm in enumerate(names):
            ax.plot(t, comp[:, j], lw=1.0, label=f"${nm}$".replace("ω", r"\omega"))
        ax.plot(t, np.linalg.norm(comp, axis=1), lw=1.4, color="k", ls="--", label="norm")
        ax.set_ylabel(f"camera {what} velocity [{unit}]")
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.legend(loc="upper right", fontsize=8, ncol=4)
        ax.grid(True, alpha=0.3)
    axs[1].set_title("commanded camera twist (camera frame)", fontsize=10)

    ax = axs[3]
    for j in range(log.qdot.shape[1]):
        ax.plot(t, log.qdot[:, j], lw=1.0, label=rf"$\dot q_{{{j + 1}}}$")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("joint velocity [rad/s]")
    ax.set_xlabel("time [s]")
    ax.set_title("joint velocity commands", fontsize=10)
    ax.legend(loc="upper right", fontsize=8, ncol=min(8, log.qdot.shape[1]))
    ax.grid(True, alpha=0.3)
    ax.set_xlim(t[0], t[-1] + log.dt)

    if title is None:
        fin = np.flatnonzero(np.isfinite(log.image_error_px))
        err_txt = "no image error (no task)" if fin.size == 0 else (
            f"final image error {log.image_error_px[-1]:.2f} px" if fin[-1] == len(t) - 1
            else f"last image error {log.image_error_px[fin[-1]]:.2f} px at t = {t[fin[-1]]:.1f} s")
        title = (f"Servo run{_law_label(log, law)}: {t[-1] + log.dt:.1f} s, {err_txt}, "
                 f"final status {log.status[-1]}")
    fig.suptitle(title, fontsize=12)
    return _save(fig, out)


# --------------------------------------------------------------------------------------------------
# Fig. 5a-b, 6: image plane
# --------------------------------------------------------------------------------------------------


def _fit_indices(log: SimulationLog) -> list[int]:
    """Ticks whose output carries a usable (non-static) trajectory fit with a valid marker."""
    idx = []
    for i, o in enumerate(log.outputs):
        fit = o.info.get("fit")
        if isinstance(fit, TrajectoryFit) and fit.model != "static" and bool(np.any(fit.valid)) \
                and o.status.value not in HELD_STATUSES:
            idx.append(i)
    return idx


def _pick(idx: list[int], n: int) -> list[int]:
    if len(idx) <= n:
        return idx
    pos = np.unique(np.round(np.linspace(0, len(idx) - 1, n)).astype(int))
    return [idx[p] for p in pos]


def plot_image_trajectories(log: SimulationLog, scenario: Scenario, path: PathLike, *, n_fits: int = 3,
                            law: str | None = None, title: str | None = None, dpi: int = 100) -> Path:
    """The image plane of a run (paper Fig. 5a-b and 6).

    Drawn in pixels on the full image (``0..width`` right, ``0..height`` down, as the camera
    sees it): each marker's observed track (noisy detections, gaps where unseen) with its first
    detection (circle), the fitted trajectories (the model's orbit ``fit.predict`` over one period)
    at ``n_fits`` times spread over the run with the points servoed on at those times (small
    squares), the desired points (black crosses) and the final
    points the law servoes on (``features_px`` of the last tick that had them: the predicted
    phase-aligned points of the ``phase`` law, the observed points of ``classic``).

    Args:
        log: a closed-loop run.
        scenario: its scenario (camera and desired pixels).
        path: output ``.png`` file.
        n_fits: how many fitted orbits to draw per marker (first, last and evenly between).
        law: the law's name, for the default title (default: guessed from the diagnostics).
        title: figure title (default: a summary).
        dpi: resolution; the PNG is 12 x 7.5 in, i.e. 1200 x 750 px at 100 dpi.

    Returns:
        The path written.

    Raises:
        ValueError: empty log, ``n_fits < 0``, marker count differing from the scenario's, or a
            path not ending in ``.png``.
        OSError: the path cannot be written.
    """
    _check_log(log)
    out = _check_path(path)
    if int(n_fits) < 0:
        raise ValueError(f"n_fits must be >= 0, got {n_fits}")
    cam = scenario.camera
    desired = np.asarray(scenario.desired_pixels, dtype=float)
    k = desired.shape[0]
    if log.pixels.shape[1] != k:
        raise ValueError(f"log has {log.pixels.shape[1]} markers, scenario {k}")
    fig = _new_figure(12.0, 7.5, dpi)
    ax = fig.add_subplot(1, 1, 1)
    ax.add_patch(Rectangle((0, 0), cam.width, cam.height, fill=False, ec="0.3", lw=1.0))
    colors = marker_colors(k)  # (the viewer's: marker i in one colour)

    for i in range(k):
        tr = log.pixels[:, i, :]
        ax.plot(tr[:, 0], tr[:, 1], lw=0.6, color=colors[i], alpha=0.55)
        seen = np.flatnonzero(np.all(np.isfinite(tr), axis=1))
        if seen.size:
            ax.plot(*tr[seen[0]], "o", ms=7, mfc="white", mec=colors[i], mew=1.8)

    fit_idx = _pick(_fit_indices(log), int(n_fits))
    styles = [":", "--", "-.", "-"]
    fit_handles: list[Line2D] = []
    phases = np.linspace(0.0, 2 * math.pi, 241)
    for j, ti in enumerate(fit_idx):
        fit = log.outputs[ti].info["fit"]
        ls = styles[-1] if j == len(fit_idx) - 1 else styles[j % (len(styles) - 1)]
        alpha = 0.45 + 0.55 * (j + 1) / len(fit_idx)
        pred = fit.predict(phases)  # (k, m, 2) normalised
        for i in range(k):
            if not fit.valid[i]:
                continue
            px = cam.to_pixels(pred[i])
            ax.plot(px[:, 0], px[:, 1], ls=ls, lw=1.6, color=colors[i], alpha=alpha)
        if j < len(fit_idx) - 1:  # the points servoed on at that time (the last: big squares below)
            f = log.outputs[ti].features_px
            ax.scatter(f[:, 0], f[:, 1], s=22, marker="s", c=colors, alpha=alpha,
                       edgecolors="k", linewidths=0.5, zorder=4)
        fit_handles.append(Line2D([], [], ls=ls, lw=1.6, color="0.3", alpha=alpha,
                                  label=f"fitted orbit at t = {log.t[ti]:.1f} s"))

    final = None
    for o in reversed(log.outputs):
        if np.any(np.all(np.isfinite(o.features_px), axis=1)):
            final = o
            break
    if final is not None:
        f = final.features_px
        for i in range(k):
            if np.all(np.isfinite(f[i])):
                ax.plot(*f[i], "s", ms=9, mfc="none", mec=colors[i], mew=2.0)
    ax.plot(desired[:, 0], desired[:, 1], "x", ms=11, mew=2.5, color="k", zorder=5)
    for i in range(k):
        ax.annotate(f"{i}", desired[i], textcoords="offset points", xytext=(7, 7), fontsize=9)

    handles: list[Any] = [Line2D([], [], color=colors[i], lw=1.0, label=f"marker {i} observed")
                          for i in range(k)]
    handles += [Line2D([], [], ls="", marker="o", ms=7, mfc="white", mec="0.3", mew=1.8,
                       label="first detection")]
    handles += fit_handles
    if final is not None:
        handles.append(Line2D([], [], ls="", marker="s", ms=9, mfc="none", mec="0.3", mew=2.0,
                              label=f"servoed points at t = {final.t:.1f} s"))
    handles.append(Line2D([], [], ls="", marker="x", ms=11, mew=2.5, color="k", label="desired points"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, borderaxespad=0.0)
    ax.set_xlim(-0.02 * cam.width, 1.02 * cam.width)
    ax.set_ylim(1.02 * cam.height, -0.02 * cam.height)  # image y down
    ax.set_aspect("equal")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px] (down)")
    ax.grid(True, alpha=0.25)
    if title is None:
        note = "" if fit_idx else " — no trajectory fits (law servoes on the raw points)"
        title = (f"Image plane{_law_label(log, law)}, {cam.width}x{cam.height} px, "
                 f"{log.t[-1] + log.dt:.1f} s{note}")
    ax.set_title(title, fontsize=11)
    return _save(fig, out)


# --------------------------------------------------------------------------------------------------
# Fig. 7: spin axes
# --------------------------------------------------------------------------------------------------


def plot_spin_axes(results: Mapping[str, SimulationLog], path: PathLike, *, title: str | None = None,
                   dpi: int = 100) -> Path:
    """One row per spin axis: image error, camera linear and angular speed vs time (paper Fig. 7).

    Rows are ordered x, y, z, oblique, then any other key in the mapping's order; the time axes
    are shared. Held intervals are shaded grey.

    Args:
        results: spin axis name -> the run's log.
        path: output ``.png`` file.
        title: figure title.
        dpi: resolution; the PNG is 14 in wide and 0.6 + 2.8 in per row, i.e. 1400 x 900 px for
            three rows at 100 dpi.

    Returns:
        The path written.

    Raises:
        ValueError: empty mapping or an empty log; a path not ending in ``.png``.
        OSError: the path cannot be written.
    """
    if not results:
        raise ValueError("results is empty: give at least one spin axis -> log")
    for name, log in results.items():
        _check_log(log, f"results[{name!r}]")
    out = _check_path(path)
    names = [a for a in _AXIS_ORDER if a in results] + [a for a in results if a not in _AXIS_ORDER]
    n = len(names)
    fig = _new_figure(14.0, 0.6 + 2.8 * n, dpi)
    axs = np.atleast_2d(fig.subplots(n, 3, sharex=True, squeeze=False))
    for r, name in enumerate(names):
        log = results[name]
        tw = _twists(log)
        row = axs[r]
        held = _shade_status(row, log)
        row[0].plot(log.t, _floor(log.image_error_px), color="k", lw=1.2, label="RMS image error")
        row[0].set_yscale("log")
        row[0].set_ylabel(f"spin about {name}\nimage error [px]")
        row[1].plot(log.t, np.linalg.norm(tw[:, :3], axis=1), color="tab:blue", lw=1.1)
        row[1].set_ylabel("camera speed |v| [m/s]")
        row[2].plot(log.t, np.linalg.norm(tw[:, 3:], axis=1), color="tab:green", lw=1.1)
        row[2].set_ylabel("camera rate |ω| [rad/s]")
        if held:
            row[0].legend(handles=held, loc="upper right", fontsize=8)
        for ax in row:
            ax.grid(True, alpha=0.3)
        for ax in row[1:]:
            ax.set_ylim(bottom=0.0)
    axs[0, 0].set_title("image error (log scale)", fontsize=10)
    axs[0, 1].set_title("camera linear speed", fontsize=10)
    axs[0, 2].set_title("camera angular speed", fontsize=10)
    for ax in axs[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title or "Servoing with the target spinning about different axes", fontsize=12)
    return _save(fig, out)


# --------------------------------------------------------------------------------------------------
# Fig. 2g-h: classic vs phase
# --------------------------------------------------------------------------------------------------


def plot_classic_vs_phase(log_classic: SimulationLog, log_phase: SimulationLog, path: PathLike, *,
                          labels: tuple[str, str] = ("classic IBVS", "phase-aligned trajectories"),
                          title: str | None = None, dpi: int = 100) -> Path:
    """Image error and camera speed vs time for classic IBVS and the trajectory law (paper Fig. 2g-h).

    Top: RMS image error [px] (log scale), the moving points for classic, the phase-aligned
    residual for the trajectory law. Bottom: camera linear speed [m/s]. Classic keeps chasing
    the spinning points (its error and speed oscillate); the trajectory law decays.

    Args:
        log_classic, log_phase: the two runs (same scenario).
        path: output ``.png`` file.
        labels: legend labels of the two runs.
        title: figure title.
        dpi: resolution; the PNG is 10 x 7 in, i.e. 1000 x 700 px at 100 dpi.

    Returns:
        The path written.

    Raises:
        ValueError: an empty log; a path not ending in ``.png``.
        OSError: the path cannot be written.
    """
    _check_log(log_classic, "log_classic")
    _check_log(log_phase, "log_phase")
    out = _check_path(path)
    fig = _new_figure(10.0, 7.0, dpi)
    axs = fig.subplots(2, 1, sharex=True)
    for log, label, color in ((log_classic, labels[0], "tab:red"), (log_phase, labels[1], "tab:blue")):
        axs[0].plot(log.t, _floor(log.image_error_px), color=color, lw=1.2, label=label)
        axs[1].plot(log.t, np.linalg.norm(_twists(log)[:, :3], axis=1), color=color, lw=1.1, label=label)
    axs[0].set_yscale("log")
    axs[0].set_ylabel("RMS image error [px]")
    axs[0].set_title("feature error", fontsize=10)
    axs[1].set_ylabel("camera speed |v| [m/s]")
    axs[1].set_ylim(bottom=0.0)
    axs[1].set_title("camera linear speed", fontsize=10)
    axs[1].set_xlabel("time [s]")
    for ax in axs:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=9)
    fig.suptitle(title or "Classic IBVS oscillates on a tumbling target; the trajectory law converges",
                 fontsize=12)
    return _save(fig, out)


# --------------------------------------------------------------------------------------------------
# law comparison: pose error modulo spin
# --------------------------------------------------------------------------------------------------


def pose_errors(log: SimulationLog, scenario: Scenario) -> tuple[FloatArray, FloatArray]:
    """Pose error modulo the target's spin at every tick: translation [mm], rotation [deg] (DESIGN §6).

    For a still target, the plain pose error to the desired camera pose.
    """
    tgt = scenario.target
    spinning = abs(tgt.rate) > 1e-9
    dtr, drot, _ = pose_error_modulo_spin(log.camera_poses, scenario.desired_pose,
                                          tgt.center if spinning else None, tgt.axis if spinning else None)
    return dtr * 1e3, np.degrees(drot)


def plot_law_comparison(logs: Mapping[str, SimulationLog], scenario: Scenario, path: PathLike, *,
                        title: str | None = None, dpi: int = 100) -> Path:
    """Pose error modulo spin vs time for each law, log scale (one figure, two panels).

    Top: translation error [mm]; bottom: rotation error [deg], both modulo the best rotation
    about the spin axis (DESIGN §6), with the convergence thresholds (10 mm, 1 deg) dashed.

    Args:
        logs: law name -> run log (all on ``scenario``).
        scenario: the scenario (desired pose and the target's spin axis: the world's truth).
        path: output ``.png`` file.
        title: figure title.
        dpi: resolution; the PNG is 11 x 7.5 in, i.e. 1100 x 750 px at 100 dpi.

    Returns:
        The path written.

    Raises:
        ValueError: no logs, an empty log; a path not ending in ``.png``.
        OSError: the path cannot be written.
    """
    if not logs:
        raise ValueError("logs is empty: give at least one law -> log")
    for name, log in logs.items():
        _check_log(log, f"logs[{name!r}]")
    out = _check_path(path)
    fig = _new_figure(11.0, 7.5, dpi)
    axs = fig.subplots(2, 1, sharex=True)
    for i, (name, log) in enumerate(logs.items()):
        dtr, drot = pose_errors(log, scenario)
        c = _law_color(name, i)
        axs[0].plot(log.t, _floor(dtr), color=c, lw=1.3, label=name)
        axs[1].plot(log.t, _floor(drot), color=c, lw=1.3, label=name)
    axs[0].axhline(CONVERGED_TRANSLATION * 1e3, color="k", ls="--", lw=0.9, label="converged: 10 mm")
    axs[1].axhline(math.degrees(CONVERGED_ROTATION), color="k", ls="--", lw=0.9, label="converged: 1 deg")
    axs[0].set_ylabel("translation error [mm]")
    axs[1].set_ylabel("rotation error [deg]")
    axs[1].set_xlabel("time [s]")
    axs[0].set_title("camera position error modulo spin", fontsize=10)
    axs[1].set_title("camera orientation error modulo spin", fontsize=10)
    for ax in axs:
        ax.set_yscale("log")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, borderaxespad=0.0)
    if title is None:
        tgt = scenario.target
        title = (f"Pose error modulo spin per law: target spinning at {tgt.rate:g} rad/s, "
                 f"standoff {scenario.standoff:g} m")
    fig.suptitle(title, fontsize=12)
    return _save(fig, out)
