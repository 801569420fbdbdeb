"""3D viewer of a servo run in meshcat: arm, satellite mock-up, camera frustum and image panel.

:class:`MeshcatViewer` draws, in a browser (meshcat, three.js):

* the arm with its visual meshes (Pinocchio's ``MeshcatVisualizer``);
* the target: its boxes (or, when it has none, a plate behind the markers) and one sphere per
  marker, each marker in its own colour, all moved with ``target.pose(t)``;
* each marker's orbit, the 3D circle it runs on about the spin axis (static, drawn once);
* the camera frustum at ``panel_depth`` and, on its far plane, an *image panel*: pixel
  ``(u, v)`` is drawn at ``d·((u-cx)/fx, (v-cy)/fy, 1)`` in the camera frame, so the panel is the
  image as the camera sees it. On it: observed markers (spheres), the points the law servoes on
  (``features_px``, cubes), the desired points (discs) and the fitted traces (polylines).

The viewer is evaluation tooling (DESIGN §2): it reads the world's truth (target pose) and the
servo's output; the controller never imports it.

Cost. Geometry is sent once; :meth:`MeshcatViewer.update` sends only transforms (one zmq round
trip each: the arm's links, the target, the camera and the panel points that moved), and trace
geometry at most every ``trace_every`` sent frames. ``rate_limit_hz`` bounds the sending rate in
wall time: between two sends an update only stores its state (microseconds), and
:meth:`MeshcatViewer.flush` sends the last stored one.

Replay. :meth:`MeshcatViewer.record` stores every update (at most ``fps`` frames per simulated
second, independent of the rate limit); :meth:`MeshcatViewer.save_html` writes a self-contained
HTML file (meshcat's static scene plus a ``meshcat.animation`` replay) that opens from
``file://`` without a server.

Not thread-safe: call a viewer from one thread only (it owns one zmq REQ socket).
"""

from __future__ import annotations

import contextlib
import io
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import zmq
from meshcat.animation import Animation
from numpy.typing import ArrayLike, NDArray
from pinocchio.visualize import MeshcatVisualizer

from armservo._validate import as_points, as_vector, finite, positive
from armservo.arm import Arm
from armservo.camera import Camera
from armservo.colors import PALETTE, RGB, marker_colors
from armservo.target import RigidTarget

if TYPE_CHECKING:
    from armservo.servo import ServoOutput
    from armservo.simulation import World

FloatArray = NDArray[np.float64]
ROOT = "armservo"
_HIDDEN_SCALE = 1e-6  # a hidden panel point is scaled down to nothing (see _point_matrix)
_ZMQ_TIMEOUT_MS = 30_000


def _hex(c: Sequence[float]) -> int:
    r, g, b = (round(255 * min(max(float(x), 0.0), 1.0)) for x in c[:3])
    return (r << 16) | (g << 8) | b


def _translation(p: ArrayLike) -> FloatArray:
    M = np.eye(4)
    M[:3, 3] = np.asarray(p, dtype=float)
    return M


def _line_object(points: FloatArray, color: RGB | None = None, colors: FloatArray | None = None,
                 kind: str = "segments", opacity: float = 1.0) -> mg.Object:
    """A meshcat line object: ``points`` (n, 3) [m]; per-vertex ``colors`` (n, 3) or one colour."""
    pos = np.ascontiguousarray(points, dtype=np.float32).T
    if colors is not None:
        geom = mg.PointsGeometry(pos, np.ascontiguousarray(colors, dtype=np.float32).T)
        mat = mg.LineBasicMaterial(vertexColors=True, opacity=opacity)
    else:
        geom = mg.PointsGeometry(pos)
        mat = mg.LineBasicMaterial(color=_hex(color or (1.0, 1.0, 1.0)), opacity=opacity)
    cls = {"segments": mg.LineSegments, "loop": mg.LineLoop, "strip": mg.Line}[kind]
    return cls(geom, mat)


def _drain(stream: IO[bytes] | None) -> None:
    """Read a pipe to its end so the meshcat server never blocks on a full pipe."""
    if stream is None:
        return
    with contextlib.suppress(Exception):
        for _ in iter(stream.readline, b""):
            pass


@dataclass
class _State:
    t: float
    q: FloatArray
    observed: FloatArray
    features: FloatArray | None
    traces: list[FloatArray] | None


@dataclass
class _Recording:
    fps: float
    t0: float | None = None
    last_frame: int = -1
    last_trace_frame: int = -(10**9)
    frames: list[tuple[int, dict[str, FloatArray], dict[str, tuple[FloatArray, bool]]]] = field(
        default_factory=list)
    traces: list[tuple[int, FloatArray, FloatArray]] = field(default_factory=list)


class MeshcatViewer:
    """Meshcat view of an eye-in-hand servo: arm, target, camera frustum and image panel.

    Args:
        arm: the arm (its ``visual_model()`` gives the meshes).
        camera: the camera intrinsics (frustum and pixel -> panel mapping).
        target: the world's target (boxes, markers, spin axis, ``pose(t)``).
        zmq_url: attach to a running ``meshcat-server`` (e.g. ``"tcp://127.0.0.1:6000"``);
            None starts a server subprocess owned by this viewer.
        open_browser: open :attr:`url` in the system browser.
        desired_px: (k, 2) desired marker pixels [px] shown on the panel (see
            :meth:`set_desired`).
        rate_limit_hz: send at most this many frames per wall-clock second [Hz]; None or 0:
            send every update.
        panel_depth: depth of the frustum's far plane, where the image panel lies [m].
        trace_every: send trace geometry at most every this many sent frames (and record it
            at most every this many recorded frames).
        max_trace_points: polylines are decimated to at most this many vertices each.
        marker_radius: radius of the marker spheres on the target [m].
        set_view: aim meshcat's camera at the arm and the target (see :meth:`set_view`).
        floor_grid: replace meshcat's 20 m grid by a floor grid of 0.1 m cells sized to the
            scene (headless software renderers drop the big grid's lines that pass behind the
            eye).
        quiet: swallow meshcat's "You can open the visualizer..." print.
        clock: wall clock for the rate limit [s] (monotonic; ``time.perf_counter`` by default,
            injectable so the limiter can be tested without timing).

    Attributes:
        url: web address to open; zmq_url: address for other meshcat clients.
        colors: marker i's RGB colour (target sphere, orbit, panel points, trace).
        point_radius: radius of the panel's points [m].
        timing: wall time of the last send, ``{"transforms_s", "traces_s"}`` [s].

    Raises:
        ConnectionError: ``zmq_url`` given but no meshcat server answers there.
    """

    def __init__(
        self,
        arm: Arm,
        camera: Camera,
        target: RigidTarget,
        *,
        zmq_url: str | None = None,
        open_browser: bool = False,
        desired_px: ArrayLike | None = None,
        rate_limit_hz: float | None = None,
        panel_depth: float = 0.15,
        trace_every: int = 10,
        max_trace_points: int = 200,
        marker_radius: float = 0.008,
        set_view: bool = True,
        floor_grid: bool = True,
        quiet: bool = True,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.arm, self.camera, self.target = arm, camera, target
        self._clock = clock
        self.k = target.k
        self.colors = marker_colors(self.k)
        self.panel_depth = positive(panel_depth, "panel_depth")
        if int(trace_every) < 1:
            raise ValueError(f"trace_every must be >= 1, got {trace_every}")
        self.trace_every = int(trace_every)
        self.max_trace_points = max(2, int(max_trace_points))
        self.marker_radius = positive(marker_radius, "marker_radius")
        self._min_interval = 0.0
        self.rate_limit_hz = rate_limit_hz  # property: sets _min_interval

        if zmq_url is not None:
            _check_server(zmq_url)
        out = io.StringIO()
        with contextlib.redirect_stdout(out) if quiet else contextlib.nullcontext():
            self._vis = meshcat.Visualizer(zmq_url=zmq_url)
        window = self._vis.window
        self._server_proc = window.server_proc
        if self._server_proc is not None:
            for stream in (self._server_proc.stdout, self._server_proc.stderr):
                threading.Thread(target=_drain, args=(stream,), daemon=True,
                                 name="meshcat-server-drain").start()
        window.zmq_socket.setsockopt(zmq.RCVTIMEO, _ZMQ_TIMEOUT_MS)
        window.zmq_socket.setsockopt(zmq.LINGER, 0)
        self._closed = False

        # Panel geometry: pixel -> camera frame on the plane z = panel_depth.
        d = self.panel_depth
        w, h = camera.width / camera.fx * d, camera.height / camera.fy * d
        self._panel_size = (w, h)
        self.point_radius = 0.012 * max(w, h)  # [m]: ~8 px of a 640 px image

        self._last_tf: dict[str, FloatArray] = {}
        self._last_q: FloatArray | None = None
        self._state: _State | None = None
        self._pending = False
        self._sends = 0
        self._sends_at_trace = -(10**9)
        self._trace_pending = False
        self._rec: _Recording | None = None
        self._rec_active = False
        self._rec_data = arm.model.createData()
        self.desired_px: FloatArray | None = None
        self.timing: dict[str, float] = {}

        self._root = self._vis[ROOT]
        self.scene_offset = np.zeros(3)  # world point at meshcat's origin [m] (see set_view)
        try:
            self._build_robot()
            self._build_target()
            self._build_camera()
            if floor_grid:
                self._build_floor()
            if desired_px is not None:
                self.set_desired(desired_px)
            if set_view:
                self.set_view()
            self.update(0.0, arm.q_home, np.full((self.k, 2), np.nan))
            self._next_send = -math.inf  # the caller's first update is always sent
        except BaseException:
            self.close()
            raise
        if open_browser:
            self._vis.open()

    # ----------------------------------------------------------------- properties
    @property
    def url(self) -> str:
        """Web address of the live viewer (``http://127.0.0.1:7000/static/`` or similar)."""
        return str(self._vis.url())

    @property
    def zmq_url(self) -> str:
        """zmq address of the meshcat server (to attach another client)."""
        return str(self._vis.window.zmq_url)

    @property
    def visualizer(self) -> meshcat.Visualizer:
        """The underlying ``meshcat.Visualizer`` (root path ``/meshcat``)."""
        return self._vis

    @property
    def world(self) -> meshcat.Visualizer:
        """Node whose frame is the world frame of the arm and target: add your own objects
        here in world coordinates [m] (the meshcat scene is shifted, see :meth:`set_view`)."""
        return self._root

    @property
    def rate_limit_hz(self) -> float | None:
        """Maximum sending rate [Hz] (None: every update is sent)."""
        return None if self._min_interval == 0.0 else 1.0 / self._min_interval

    @rate_limit_hz.setter
    def rate_limit_hz(self, value: float | None) -> None:
        if value is None or value == 0:
            self._min_interval = 0.0
        else:
            self._min_interval = 1.0 / positive(value, "rate_limit_hz")
        self._next_send = -math.inf  # a new rate starts a new schedule: the next update goes

    @property
    def recording(self) -> bool:
        """True between :meth:`record` and :meth:`stop_recording`."""
        return self._rec is not None and self._rec_active

    @property
    def recorded_frames(self) -> int:
        """Frames stored for the replay."""
        return 0 if self._rec is None else len(self._rec.frames)

    # ----------------------------------------------------------------- scene building
    def _build_robot(self) -> None:
        self._viz = MeshcatVisualizer(self.arm.model, None, self.arm.visual_model())
        self._viz.initViewer(viewer=self._vis)
        self._viz.loadViewerModel(rootNodeName=f"{ROOT}/robot")
        gm = self._viz.visual_model
        self._geom_paths = [f"{ROOT}/robot/visuals/{g.name}" for g in gm.geometryObjects]
        self._rec_gdata = gm.createData()

    def _build_target(self) -> None:
        tgt = self._root["target"]
        boxes = self.target.boxes
        if boxes:
            for i, box in enumerate(boxes):
                node = tgt["boxes"][str(i)]
                node.set_object(mg.Box(list(box.size)),
                                mg.MeshLambertMaterial(color=_hex(box.color)))
                node.set_transform(box.placement.homogeneous)
        else:
            size, placement = _fallback_plate(self.target, self.marker_radius)
            node = tgt["boxes"]["plate"]
            node.set_object(mg.Box(list(size)), mg.MeshLambertMaterial(color=0x5a5f6a))
            node.set_transform(placement)
        for i, (p, c) in enumerate(zip(self.target.markers, self.colors, strict=True)):
            node = tgt["markers"][str(i)]
            node.set_object(mg.Sphere(self.marker_radius), mg.MeshLambertMaterial(color=_hex(c)))
            node.set_transform(_translation(p))
        if self.target.rate != 0.0:
            for i, circle in enumerate(self.orbits()):
                self._root["orbits"][str(i)].set_object(
                    _line_object(circle, self.colors[i], kind="loop"))

    def orbits(self, n: int = 96) -> list[FloatArray]:
        """Each marker's 3D circle about the spin axis through the target centre, as (n, 3)
        world points [m]."""
        a = self.target.axis
        c = self.target.center
        out = []
        ang = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        for p in self.target.markers_world(0.0):
            r = p - c
            along = float(r @ a)
            radial = r - along * a
            rad = float(np.linalg.norm(radial))
            if rad < 1e-9:  # a marker on the axis does not move
                out.append(np.tile(p, (n, 1)))
                continue
            e1 = radial / rad
            e2 = np.cross(a, e1)
            ring = np.outer(np.cos(ang), e1) + np.outer(np.sin(ang), e2)
            out.append(c + along * a + rad * ring)
        return out

    def pixels_to_panel(self, pixels: ArrayLike, dz: float = 0.0) -> FloatArray:
        """Pixels (n, 2) [px] -> points (n, 3) on the image panel, camera frame [m].

        ``d·((u-cx)/fx, (v-cy)/fy, 1)`` with ``d = panel_depth + dz``; NaN rows stay NaN.
        """
        p = as_points(pixels, 2, "pixels", allow_nan=True)
        cam = self.camera
        d = self.panel_depth + dz
        return np.column_stack((d * (p[:, 0] - cam.cx) / cam.fx, d * (p[:, 1] - cam.cy) / cam.fy,
                                np.full(len(p), d)))

    def _build_camera(self) -> None:
        cam = self.camera
        corners_px = np.array([[0.0, 0.0], [cam.width, 0.0], [cam.width, cam.height],
                               [0.0, cam.height]])
        far = self.pixels_to_panel(corners_px)
        segs = []
        for i in range(4):
            segs += [np.zeros(3), far[i], far[i], far[(i + 1) % 4]]
        node = self._root["camera"]
        node["frustum"].set_object(_line_object(np.array(segs), (1.0, 0.9, 0.2)))
        # Panel fill slightly behind the plane, so points and traces lie in front of it.
        w, h = self._panel_size
        centre = self.pixels_to_panel([[cam.width / 2, cam.height / 2]], dz=0.002)[0]
        panel = node["panel"]
        panel["fill"].set_object(mg.Box([w, h, 1e-4]),
                                 mg.MeshBasicMaterial(color=0xffffff, opacity=0.35))
        panel["fill"].set_transform(_translation(centre))
        r = self.point_radius
        self._obs_paths, self._feat_paths = [], []
        for i, c in enumerate(self.colors):
            path = f"{ROOT}/camera/panel/observed/{i}"
            self._vis[path].set_object(mg.Sphere(r), mg.MeshLambertMaterial(color=_hex(c)))
            self._obs_paths.append(path)
            path = f"{ROOT}/camera/panel/features/{i}"
            dark = tuple(0.55 * x for x in c)
            self._vis[path].set_object(mg.Box([1.5 * r, 1.5 * r, 1.5 * r]),
                                       mg.MeshLambertMaterial(color=_hex(dark)))
            self._feat_paths.append(path)
        self._trace_path = f"{ROOT}/camera/panel/traces/live"

    def _build_floor(self, cell: float = 0.1) -> None:
        home_cam = self.arm.camera_pose(self.arm.q_home).translation
        pts = np.vstack([np.zeros(3), self.target.center, home_cam])
        lo = np.floor((pts[:, :2].min(axis=0) - 0.4) / cell) * cell
        hi = np.ceil((pts[:, :2].max(axis=0) + 0.4) / cell) * cell
        segs = []
        for x in np.arange(lo[0], hi[0] + cell / 2, cell):
            segs += [[x, lo[1], 0.0], [x, hi[1], 0.0]]
        for y in np.arange(lo[1], hi[1] + cell / 2, cell):
            segs += [[lo[0], y, 0.0], [hi[0], y, 0.0]]
        self._vis["/Grid"].set_property("visible", False)
        self._root["floor"].set_object(_line_object(np.array(segs), (0.62, 0.66, 0.72)))

    def set_desired(self, desired_px: ArrayLike) -> None:
        """Show the desired marker pixels (k, 2) [px] as discs on the panel (fixed)."""
        px = as_points(desired_px, 2, "desired_px", allow_nan=False, rows=self.k)
        self.desired_px = px
        pts = self.pixels_to_panel(px, dz=0.001)
        r = self.point_radius
        # meshcat cylinders run along y: turn them to lie flat on the panel (axis along z).
        R = np.eye(4)
        R[:3, :3] = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
        for i, (p, c) in enumerate(zip(pts, self.colors, strict=True)):
            node = self._vis[f"{ROOT}/camera/panel/desired/{i}"]
            node.set_object(mg.Cylinder(2e-4, 1.8 * r),
                            mg.MeshBasicMaterial(color=_hex(c), opacity=0.55))
            M = R.copy()
            M[:3, 3] = p
            node.set_transform(M)

    # ----------------------------------------------------------------- default view
    def scene_points(self) -> FloatArray:
        """(n, 3) world points [m] the default view frames: the arm's joints at home (with a
        margin for the links), the camera frustum, the target's boxes at phase 0 and its markers'
        orbits."""
        model, data = self.arm.model, self._rec_data
        pin.forwardKinematics(model, data, self.arm.q_home)
        pin.updateFramePlacements(model, data)
        pts = []
        cube = 0.08 * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        for M in data.oMi[1:]:
            pts.append(M.translation + cube)
        base = np.array(data.oMi[1].translation)
        pts.append(np.array([[base[0], base[1], 0.0]]) + cube * [1, 1, 0])
        cam = data.oMf[self.arm.camera_frame_id]
        cam_corners = self.pixels_to_panel([[0, 0], [self.camera.width, 0],
                                            [0, self.camera.height],
                                            [self.camera.width, self.camera.height]])
        pts.append(cam_corners @ cam.rotation.T + cam.translation)
        body = [self.target.markers]
        if self.target.boxes:
            for box in self.target.boxes:
                corners = 0.5 * np.array(box.size) * np.sign(cube)
                body.append(corners @ box.placement.rotation.T + box.placement.translation)
        else:
            size, M = _fallback_plate(self.target, self.marker_radius)
            corners = 0.5 * np.array(size) * np.sign(cube)
            body.append(corners @ M[:3, :3].T + M[:3, 3])
        T0 = self.target.placement
        pts.append(np.vstack(body) @ T0.rotation.T + T0.translation)
        if self.target.rate != 0.0:  # the markers' orbits (the boxes only at phase 0)
            pts.extend(self.orbits(16))
        return np.vstack(pts)

    def set_view(self, eye_offset: ArrayLike | None = None, look_at: ArrayLike | None = None,
                 *, azimuth_deg: float = 35.0, elevation_deg: float = 20.0,
                 distance_scale: float = 1.0, aspect: float = 4 / 3) -> None:
        """Aim meshcat's default camera.

        meshcat 0.3.2's orbit controls always look at (and orbit about) the scene origin, so
        the viewer shifts the whole scene (arm, target, floor, axes) to put ``look_at`` at the
        origin; world coordinates stay valid under :attr:`world`.

        Args:
            eye_offset: eye position relative to ``look_at`` in the world frame [m]. Default:
                from the side of the base -> target line, turned ``azimuth_deg`` toward the arm
                (behind the camera, so the image panel is seen as the camera sees it) and
                ``elevation_deg`` up, at the distance that frames :meth:`scene_points`.
            look_at: world point at the view centre [m]; default: the centre of the framed
                points as seen from the eye.
            distance_scale: multiplies the default eye distance.
            aspect: window width / height assumed for the framing.

        Raises:
            ValueError / TypeError: a point that is not a finite 3-vector, a scale or aspect
                that is not finite and > 0.
        """
        look = None if look_at is None else as_vector(look_at, 3, "look_at")
        distance_scale, aspect = positive(distance_scale, "distance_scale"), positive(aspect, "aspect")
        P = self.scene_points()
        if eye_offset is not None:
            off = as_vector(eye_offset, 3, "eye_offset")
            C = P.mean(axis=0) if look is None else look
        else:
            base = P[:1] * 0 + self._rec_data.oMi[1].translation
            d = self.target.center - base[0]
            d[2] = 0.0
            d = d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-6 else np.array([1.0, 0, 0])
            side = np.cross([0.0, 0.0, 1.0], d)
            az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
            back = math.cos(el) * (math.cos(az) * side - math.sin(az) * d) \
                + math.sin(el) * np.array([0.0, 0.0, 1.0])
            C, dist = _frame(P, back, aspect, look)
            off = distance_scale * dist * back
        self.scene_offset = C
        shift = _translation(-C)
        self._root.set_transform(shift)
        self._vis["/Grid"].set_transform(shift)
        self._vis["/Axes"].set_transform(shift)
        self._vis["/Cameras/default"].set_transform(np.eye(4))
        # The camera object sits in three.js's y-up world frame (its parent "rotated" undoes
        # meshcat's z-up scene rotation): world (x, y, z) is (x, z, -y) there.
        self._vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(off[0]), float(off[2]), float(-off[1])])

    def set_view_panel(self, back: float = 0.02, above: float = 0.07) -> None:
        """Aim meshcat's camera at the image panel from beside the arm's camera (at its last
        drawn pose), to read the panel as the camera image with the target beyond it.

        Args:
            back: eye distance behind the optical centre, along the optical axis [m].
            above: eye offset toward the image's "up" (-y) [m]; directly behind the camera
                the arm's own links usually block the view.
        """
        q = self.arm.q_home if self._state is None else self._state.q
        T = self.arm.camera_pose(q)
        look = T.act(np.array([0.0, 0.0, self.panel_depth]))
        eye = T.act(np.array([0.0, -above, -back]))
        self.set_view(eye_offset=eye - look, look_at=look)

    # ----------------------------------------------------------------- per-frame update
    def update(
        self,
        t: float,
        q: ArrayLike,
        observed_px: ArrayLike,
        features_px: ArrayLike | None = None,
        traces_px: Sequence[ArrayLike] | None = None,
    ) -> bool:
        """Move everything to simulated time ``t`` [s] and joint positions ``q`` [rad].

        Args:
            t: simulated time [s] (target pose ``target.pose(t)``; replay time).
            q: (nq,) joint positions.
            observed_px: (k, 2) observed marker pixels [px], NaN rows for unseen markers.
            features_px: (k, 2) the points the law servoes on [px] (``ServoOutput.features_px``),
                NaN rows where none; None hides them.
            traces_px: fitted traces, a sequence of (n_i, 2) polylines [px] (e.g. one ellipse
                per marker, drawn in marker i's colour), NaN vertices break a line; None keeps
                the last ones sent.

        Returns:
            True if this frame was sent to the viewer, False if the rate limit held it back
            (it is then pending: the next send or :meth:`flush` shows the latest state).

        Raises:
            ValueError / TypeError: a time that is not finite, arrays of the wrong shape.
            RuntimeError: the viewer was closed.
        """
        if self._closed:
            raise RuntimeError("this viewer is closed")
        t = finite(t, "t")  # (a NaN time made every later recorded frame fail)
        qv = self.arm.check_q(q)
        obs = as_points(observed_px, 2, "observed_px", allow_nan=True, rows=self.k)
        feat = None if features_px is None else as_points(features_px, 2, "features_px",
                                                          allow_nan=True, rows=self.k)
        traces = None if traces_px is None else [as_points(p, 2, "traces_px[i]", allow_nan=True)
                                                 for p in traces_px]
        if self._state is not None and traces is None:
            traces = self._state.traces
        elif traces is not None:
            self._trace_pending = True
        self._state = _State(t, qv, obs, feat, traces)
        self._pending = True
        if self._rec is not None and self._rec_active:
            self._record(self._state, traces_px is not None)
        if self._min_interval > 0.0:
            now = self._clock()
            if now < self._next_send:
                return False
            # Keep the average rate when the caller's ticks do not divide the interval, without
            # bursts after a stall: credit at most half an interval of lateness (none at the
            # start of a schedule).
            late = min(now - self._next_send, 0.5 * self._min_interval) \
                if self._next_send > -math.inf else 0.0
            self._next_send = now + self._min_interval - late
        self._send()
        return True

    def simulation_callback(
        self,
        world: World,
        traces: Callable[[ServoOutput], Sequence[ArrayLike] | None] | None = None,
    ) -> Callable[[int, ServoOutput, FloatArray], None]:
        """A ``simulate(..., callback=...)`` hook that updates this viewer every tick.

        The callback does not receive the frame's pixels, so the hook shows the world's
        noiseless projections of the visible markers (it never draws from the world's noise
        generator: the run is unchanged) and the servo's ``features_px``.

        Args:
            world: the simulated world of the run.
            traces: optional ``out -> polylines [px]`` (e.g. sampled fitted ellipses).
        """

        def callback(i: int, out: ServoOutput, q: FloatArray) -> None:
            px = world.true_pixels(out.t, q)
            px[~world.visible(out.t, q)] = np.nan
            self.update(out.t, q, px, out.features_px, None if traces is None else traces(out))

        return callback

    def flush(self) -> bool:
        """Send the latest state if the rate limit held it back. Returns True if it sent."""
        if not self._pending or self._state is None:
            return False
        self._send()
        return True

    def _set_tf(self, path: str, M: FloatArray) -> None:
        last = self._last_tf.get(path)
        if last is not None and np.array_equal(last, M):
            return
        self._vis[path].set_transform(M)
        self._last_tf[path] = M

    def _point_matrix(self, p: FloatArray) -> FloatArray:
        # A hidden point is shrunk to nothing: meshcat's server appends every set_property to a
        # list it replays to each new browser, so toggling "visible" would grow without bound.
        if np.all(np.isfinite(p)):
            return _translation(p)
        M = np.diag([_HIDDEN_SCALE, _HIDDEN_SCALE, _HIDDEN_SCALE, 1.0])
        M[2, 3] = self.panel_depth
        return M

    def _send(self) -> None:
        st = self._state
        assert st is not None
        t0 = time.perf_counter()
        model = self.arm.model
        if self._last_q is None or not np.array_equal(self._last_q, st.q):
            self._viz.display(st.q)  # one message per link: skipped while the arm is at rest
            self._last_q = st.q
        cam = pin.updateFramePlacement(model, self._viz.data, self.arm.camera_frame_id)
        self._set_tf(f"{ROOT}/camera", cam.homogeneous)
        self._set_tf(f"{ROOT}/target", self.target.pose(st.t).homogeneous)
        obs = self.pixels_to_panel(st.observed, dz=-0.001)
        for path, p in zip(self._obs_paths, obs, strict=True):
            self._set_tf(path, self._point_matrix(p))
        feat = (np.full((self.k, 3), np.nan) if st.features is None
                else self.pixels_to_panel(st.features, dz=-0.0015))
        for path, p in zip(self._feat_paths, feat, strict=True):
            self._set_tf(path, self._point_matrix(p))
        t1 = time.perf_counter()
        if (self._trace_pending and st.traces is not None
                and self._sends - self._sends_at_trace >= self.trace_every):
            pos, col = self._trace_segments(st.traces)
            if len(pos):
                self._vis[self._trace_path].set_object(_line_object(pos, colors=col))
            else:
                self._vis[self._trace_path].delete()
            self._sends_at_trace = self._sends
            self._trace_pending = False
        t2 = time.perf_counter()
        self._sends += 1
        self._pending = False
        self.timing = {"transforms_s": t1 - t0, "traces_s": t2 - t1}

    def _trace_segments(self, traces: list[FloatArray]) -> tuple[FloatArray, FloatArray]:
        """Polylines [px] -> segment end points (2m, 3) on the panel and their colours."""
        pos, col = [], []
        for i, poly in enumerate(traces):
            if len(poly) < 2:
                continue
            step = max(1, math.ceil(len(poly) / self.max_trace_points))
            pts = poly[::step]
            if step > 1 and not np.array_equal(pts[-1], poly[-1]):
                pts = np.vstack((pts, poly[-1]))
            P = self.pixels_to_panel(pts, dz=-0.0005)
            ok = np.all(np.isfinite(P), axis=1)
            keep = ok[:-1] & ok[1:]
            a, b = P[:-1][keep], P[1:][keep]
            if not len(a):
                continue
            seg = np.empty((2 * len(a), 3))
            seg[0::2], seg[1::2] = a, b
            pos.append(seg)
            col.append(np.tile(self.colors[i % self.k], (len(seg), 1)))
        if not pos:
            return np.zeros((0, 3)), np.zeros((0, 3))
        return np.vstack(pos), np.vstack(col)

    # ----------------------------------------------------------------- recording / replay
    def record(self, fps: float = 30.0) -> None:
        """Start (or restart) recording updates for the replay, at most ``fps`` frames per
        simulated second [Hz]. Replay time 0 is the first recorded update."""
        self._rec = _Recording(fps=positive(fps, "fps"))
        self._rec_active = True

    def stop_recording(self) -> None:
        """Stop recording; the frames stay available to :meth:`animation` / :meth:`save_html`."""
        self._rec_active = False

    def _record(self, st: _State, new_traces: bool) -> None:
        rec = self._rec
        assert rec is not None
        if rec.t0 is None:
            rec.t0 = st.t
        frame = round((st.t - rec.t0) * rec.fps)
        if frame <= rec.last_frame:
            return
        rec.last_frame = frame
        model, data = self.arm.model, self._rec_data
        gm = self._viz.visual_model
        pin.forwardKinematics(model, data, st.q)
        pin.updateGeometryPlacements(model, data, gm, self._rec_gdata)
        tfs = {path: self._rec_gdata.oMg[i].homogeneous for i, path in enumerate(self._geom_paths)}
        cam = pin.updateFramePlacement(model, data, self.arm.camera_frame_id)
        tfs[f"{ROOT}/camera"] = cam.homogeneous
        tfs[f"{ROOT}/target"] = self.target.pose(st.t).homogeneous
        pts: dict[str, tuple[FloatArray, bool]] = {}
        obs = self.pixels_to_panel(st.observed, dz=-0.001)
        feat = (np.full((self.k, 3), np.nan) if st.features is None
                else self.pixels_to_panel(st.features, dz=-0.0015))
        for paths, P in ((self._obs_paths, obs), (self._feat_paths, feat)):
            for path, p in zip(paths, P, strict=True):
                ok = bool(np.all(np.isfinite(p)))
                pts[path] = (p if ok else np.array([0.0, 0.0, self.panel_depth]), ok)
        rec.frames.append((frame, tfs, pts))
        if (new_traces and st.traces is not None
                and frame - rec.last_trace_frame >= self.trace_every):
            pos, col = self._trace_segments(st.traces)
            rec.traces.append((frame, pos, col))
            rec.last_trace_frame = frame

    def animation(self) -> Animation:
        """The recorded frames as a ``meshcat.animation.Animation`` (paths under ``/meshcat``).

        Trace snapshots are switched on and off with ``visible`` tracks on nodes
        ``armservo/camera/panel/traces/replay/<j>`` that :meth:`save_html` creates.
        """
        if self._rec is None or not self._rec.frames:
            raise RuntimeError("nothing recorded: call record() before the updates")
        rec = self._rec
        anim = Animation(default_framerate=rec.fps)
        hidden = [_HIDDEN_SCALE] * 3
        for frame, tfs, pts in rec.frames:
            with anim.at_frame(self._vis, frame) as fr:
                for path, M in tfs.items():
                    fr[path].set_transform(M)
                for path, (p, ok) in pts.items():
                    fr[path].set_property("position", "vector3", [float(x) for x in p])
                    fr[path].set_property("scale", "vector3", [1.0, 1.0, 1.0] if ok else hidden)
        if rec.traces:
            first = rec.frames[0][0]
            with anim.at_frame(self._vis, first) as fr:
                fr[self._trace_path].set_property("visible", "boolean", False)
            keys = [f for f, _, _ in rec.traces]
            for j, f in enumerate(keys):
                path = f"{ROOT}/camera/panel/traces/replay/{j}"
                if f > first:
                    with anim.at_frame(self._vis, first) as fr:
                        fr[path].set_property("visible", "boolean", False)
                with anim.at_frame(self._vis, f) as fr:
                    fr[path].set_property("visible", "boolean", True)
                if j + 1 < len(keys):
                    with anim.at_frame(self._vis, keys[j + 1]) as fr:
                        fr[path].set_property("visible", "boolean", False)
        return anim

    def save_html(self, path: str | Path, *, animation: bool | None = None, play: bool = True,
                  repetitions: int = 1) -> Path:
        """Write a self-contained HTML file of the scene that opens without a server.

        Args:
            path: output file (parent folders are created).
            animation: include the recorded replay; default: if anything was recorded.
            play: start the replay on load.
            repetitions: how many times the replay plays (then it holds the last frame).

        Returns:
            the path written. The file embeds meshcat's JavaScript and every mesh (several MB
            for an arm with detailed meshes). While it is built, browsers connected to the live
            viewer are briefly sent the replay; the live scene is restored afterwards.
        """
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        self.flush()
        use_anim = self.recorded_frames > 0 if animation is None else bool(animation)
        if not use_anim:
            out.write_text(self._vis.static_html(), encoding="utf-8")
            return out
        anim = self.animation()
        rec = self._rec
        assert rec is not None
        replay = self._vis[f"{ROOT}/camera/panel/traces/replay"]
        for j, (_, pos, col) in enumerate(rec.traces):
            if len(pos):
                replay[str(j)].set_object(_line_object(pos, colors=col))
        self._vis.set_animation(anim, play=play, repetitions=int(repetitions))
        try:
            html = self._vis.static_html()
        finally:
            # Restore the live scene: drop the replay from connected browsers and the server.
            self._vis.set_animation(Animation(), play=False)
            replay.delete()
            if rec.traces:
                self._vis[self._trace_path].set_property("visible", True)
            self._last_tf.clear()
            self._last_q = None
            self._pending = self._state is not None
            self.flush()
        out.write_text(html, encoding="utf-8")
        return out

    # ----------------------------------------------------------------- lifetime
    def close(self) -> None:
        """Close the zmq connection and stop the server this viewer started (idempotent)."""
        if self._closed:
            return
        self._closed = True
        window = self._vis.window
        with contextlib.suppress(Exception):
            window.zmq_socket.close(linger=0)
        proc = self._server_proc
        if proc is not None and proc.poll() is None:
            proc.kill()
            with contextlib.suppress(Exception):
                proc.wait(timeout=5)

    def __enter__(self) -> MeshcatViewer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"MeshcatViewer({self.arm.name!r}, url={self.url!r})"


def _check_server(zmq_url: str, timeout_ms: int = 3000) -> None:
    """Raise ConnectionError unless a meshcat server answers at ``zmq_url``."""
    sock: zmq.Socket[bytes] = zmq.Context.instance().socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, timeout_ms)
    try:
        sock.connect(zmq_url)
        sock.send(b"url")
        sock.recv()
    except zmq.ZMQError as exc:
        raise ConnectionError(f"no meshcat server answers at {zmq_url} ({exc})") from None
    finally:
        sock.close()


def _frame(points: FloatArray, back: FloatArray, aspect: float,
           look_at: FloatArray | None, fov_deg: float = 75.0, fill: float = 0.9,
           ) -> tuple[FloatArray, float]:
    """Centre and eye distance so that ``points`` fill ``fill`` of a perspective view looking
    along ``-back`` (three.js default camera: 75 deg vertical field of view)."""
    f = -back / np.linalg.norm(back)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    ty = fill * math.tan(math.radians(fov_deg) / 2)
    tx = ty * aspect
    C = points.mean(axis=0) if look_at is None else look_at
    dist = 1.0
    for _ in range(6):
        p = points - C
        x, y, z = p @ r, p @ u, p @ f
        dist = float(max(np.max(np.abs(x) / tx - z), np.max(np.abs(y) / ty - z), 0.05))
        if look_at is not None:
            break
        # Recentre on the middle of the projected extents.
        depth = z + dist
        xs, ys = x / depth, y / depth
        C = C + dist * (0.5 * (xs.min() + xs.max()) * r + 0.5 * (ys.min() + ys.max()) * u)
    return C, dist


def _fallback_plate(target: RigidTarget,
                    margin: float) -> tuple[tuple[float, float, float], FloatArray]:
    """A thin plate behind the markers for a target without boxes: (size, body <- plate)."""
    m = target.markers
    c = m.mean(axis=0)
    if len(m) >= 3:
        _, _, Vt = np.linalg.svd(m - c)
        R = Vt.T.copy()
    else:
        R = np.eye(3)
    n_mean = None if target.normals is None else target.normals.mean(axis=0)
    if n_mean is not None and np.linalg.norm(n_mean) > 1e-9 and R[:, 2] @ n_mean < 0:
        R[:, 2] *= -1
    if np.linalg.det(R) < 0:
        R[:, 1] *= -1
    local = (m - c) @ R
    ext = local.max(axis=0) - local.min(axis=0)
    thick = max(0.01, 0.1 * float(max(ext[0], ext[1])))
    size = (float(ext[0] + 6 * margin), float(ext[1] + 6 * margin), thick)
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = c - R[:, 2] * (0.5 * thick + 0.25 * margin)
    return size, M


__all__ = ["PALETTE", "MeshcatViewer", "marker_colors"]
