"""The viewer: a run's links, a translucent "motor ghost" and the desired motion, live or recorded.

The robot is drawn twice with Pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer`:
solid at the link positions q, and as a translucent ghost at the motor positions theta
(both link side, SPEC §1), so the spring deflection theta - q is visible at a glance.
The desired trajectory q_d is drawn as the path of the end effector (a meshcat line) and,
optionally, as a faint third robot. Links can be coloured by their spring deflection
relative to ``robot.params.deflection_limit``. A run is recorded into a
:class:`meshcat.animation.Animation` and exported as one standalone page (:mod:`.page`).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

with warnings.catch_warnings():
    # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.filterwarnings("ignore", "zmq.eventloop.ioloop is deprecated", DeprecationWarning)
    import meshcat
    import meshcat.animation
    import meshcat.geometry as mg
    from pinocchio.visualize import MeshcatVisualizer
    from pinocchio.visualize.meshcat_visualizer import (
        applyScalingOnHomegeneousTransform,
        loadMesh,
    )

from ..._validation import FloatArray
from ...dynamics.model import SeaRobot
from ...engine.results import RunResult
from ...errors import (
    ConfigurationError,
    DimensionError,
    ParameterError,
    RobotFileError,
    RobotModelError,
)
from .page import overlay, rgba, standalone
from .server import start_server, stop_server

#: Default RGBA of the motor ghost (translucent orange).
GHOST_COLOR = (1.0, 0.5, 0.0, 0.4)
#: Default RGBA of the desired end-effector path and the faint desired robot (green).
DESIRED_COLOR = (0.0, 0.65, 0.2, 0.25)
#: RGB a link reaches when its spring deflection equals its limit.
DEFLECTION_COLOR = (0.9, 0.05, 0.05)

#: Root node of everything sea_pin draws; the robots live below it.
ROOT = "sea_pin"

_VERTICAL_FOV_DEG = 75.0  # meshcat's default perspective camera
_FILL = 1.15  # margin around the swept bounding box when framing the camera



def _rgb(color: Any) -> tuple[float, float, float]:
    return float(color[0]), float(color[1]), float(color[2])


def _visual_model(robot: SeaRobot) -> pin.GeometryModel:
    if robot.visual_model is not None:
        return robot.visual_model
    if robot.urdf_path is None:
        raise RobotModelError(
            f"robot '{robot.name}' has no visual geometry and no URDF to build it from; "
            "construct SeaRobot(..., visual_model=...) or load it with load_robot()"
        )
    try:
        return pin.buildGeomFromUrdf(robot.model, robot.urdf_path, pin.VISUAL,
                                     package_dirs=list(robot.package_dirs))
    except (ValueError, RuntimeError) as exc:
        raise RobotFileError(
            f"visual geometry of '{robot.urdf_path}' could not be built: {exc}") from exc


class SeaViewer:
    """The links at q (solid), the motors at theta (translucent ghost) and the desired q_d.

    Args:
        robot: The robot to draw.
        viewer: A connected ``meshcat.Visualizer``; ``None`` starts a server on 127.0.0.1
            (closed by :meth:`close`).
        ghost_color: RGBA of the motor ghost.
        link_color: RGBA of the link robot; ``None`` keeps the URDF/mesh materials.
        show_desired: ``True``/``"trace"`` draws the desired end-effector path, ``"robot"``
            also a faint third robot at q_d, ``False`` neither.
        deflection_colors: Colour each link from its own colour (no deflection) to
            :data:`DEFLECTION_COLOR` (|theta_i - q_i| at ``deflection_limit_i``).
        desired_color: RGBA of the desired path and robot.
        background: RGB of the page background.
        flat_meshes: Draw the link robot's mesh files as plain triangle meshes (Pinocchio's
            loaded geometry, one material) instead of the files themselves: smaller pages
            (UR5: 1.7 MB of triangles instead of 6.7 MB of .dae) but no per-file materials.
            The ghost and desired robots, and recoloured links, are always drawn that way.

    Attributes:
        planar: Whether all joint axes are along z (then the camera looks down the z axis).
        ee_frame: Name of the frame whose path is drawn (``"tool"`` if the model has one,
            else the last frame).
    """

    def __init__(
        self,
        robot: SeaRobot,
        viewer: meshcat.Visualizer | None = None,
        *,
        ghost_color: Sequence[float] = GHOST_COLOR,
        link_color: Sequence[float] | None = None,
        show_desired: bool | str = True,
        deflection_colors: bool = False,
        desired_color: Sequence[float] = DESIRED_COLOR,
        background: Sequence[float] = (1.0, 1.0, 1.0),
        flat_meshes: bool = False,
    ) -> None:
        if show_desired not in (True, False, "trace", "robot"):
            raise ParameterError(
                f"show_desired={show_desired!r}: expected True, False, 'trace' or 'robot'")
        self.robot = robot
        self.ghost_color = rgba(ghost_color, "ghost_color")
        self.link_color = None if link_color is None else rgba(link_color, "link_color")
        self.desired_color = rgba(desired_color, "desired_color")
        self.show_desired = "trace" if show_desired is True else show_desired
        self.deflection_colors = bool(deflection_colors)
        self.background = _rgb(rgba(background, "background"))
        self.visual_model = _visual_model(robot)
        self._owns_viewer = viewer is None
        self.viewer = start_server() if viewer is None else viewer
        try:
            self._build(flat_meshes)
        except BaseException:
            self.close()
            raise

    def _build(self, flat_meshes: bool) -> None:
        robot = self.robot
        self.ee_frame = ("tool" if robot.model.existFrame("tool")
                         else robot.model.frames[robot.model.nframes - 1].name)
        self._ee_id = robot.model.getFrameId(self.ee_frame)
        self._data = robot.model.createData()
        self.planar = self._joint_axes_along_z()
        self.flat_meshes = bool(flat_meshes) or self.deflection_colors
        self.links = self._add_robot("link", self.link_color)
        self.motors = self._add_robot("motor", self.ghost_color)
        self.desired = (self._add_robot("desired", self.desired_color)
                        if self.show_desired == "robot" else None)
        self._base_colors = self._link_base_colors()
        self.viewer["/Background"].set_property("top_color", list(self.background))
        self.viewer["/Background"].set_property("bottom_color", list(self.background))
        self.viewer["/Grid"].set_property("visible", False)
        self.viewer["/Axes"].set_property("visible", False)
        if self.planar:
            # lift the ghosts a little above the links so that coplanar faces do not z-fight
            lift = 0.02 * max(self._reach(), 1e-3)
            self.viewer[f"{ROOT}/motor"].set_transform(_translation([0.0, 0.0, lift]))
            if self.desired is not None:
                self.viewer[f"{ROOT}/desired"].set_transform(_translation([0.0, 0.0, -lift]))
        q0 = robot.q_star
        self.frame_camera(q0[None])
        self.display(q0, q0)

    # ---------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """End the server this viewer started (a viewer passed in is left running)."""
        if self._owns_viewer:
            stop_server(self.viewer)

    def __enter__(self) -> SeaViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def url(self) -> str:
        """Address of the live viewer page."""
        return str(self.viewer.url())

    @property
    def root_nodes(self) -> dict[str, str]:
        """Meshcat paths of the robots drawn: ``{"link": "/meshcat/sea_pin/link", ...}``."""
        out = {"link": f"/meshcat/{ROOT}/link", "motor": f"/meshcat/{ROOT}/motor"}
        if self.desired is not None:
            out["desired"] = f"/meshcat/{ROOT}/desired"
        return out

    # ---------------------------------------------------------------- building
    def _add_robot(self, name: str, color: tuple[float, ...] | None) -> MeshcatVisualizer:
        # A recoloured robot needs one material per mesh: .dae files load as multi-material
        # meshes that neither a colour override nor the "color" property can reach.
        viz = _Visualizer(self.robot.model, None, self.visual_model,
                          flat_meshes=color is not None or self.flat_meshes)
        viz.initViewer(viewer=self.viewer)
        viz.loadViewerModel(rootNodeName=f"{ROOT}/{name}",
                            visual_color=None if color is None else list(color))
        return viz

    def _link_base_colors(self) -> list[tuple[float, float, float]]:
        if self.link_color is not None:
            return [_rgb(self.link_color)] * len(self.visual_model.geometryObjects)
        return [_rgb(g.meshColor) for g in self.visual_model.geometryObjects]

    def _joint_axes_along_z(self) -> bool:
        model, data = self.robot.model, self._data
        pin.forwardKinematics(model, data, self.robot.q_star)
        for jid in range(1, model.njoints):
            axis_local = _revolute_axis(model, jid)
            axis = data.oMi[jid].rotation @ axis_local
            if abs(abs(axis[2]) - 1.0) > 1e-9:
                return False
        return True

    def _reach(self) -> float:
        pts = self._frame_positions(self.robot.q_star[None])
        return float(np.max(np.linalg.norm(pts - pts[0], axis=1)))

    def _frame_positions(self, qs: FloatArray) -> FloatArray:
        """Positions [m] of every frame of the model at each configuration, (len(qs)*nframes, 3)."""
        model, data = self.robot.model, self._data
        out: list[FloatArray] = []
        for q in qs:
            pin.framesForwardKinematics(model, data, q)
            out.extend(f.translation.copy() for f in data.oMf)
        return np.array(out)

    def ee_positions(self, qs: FloatArray) -> FloatArray:
        """World positions [m] of :attr:`ee_frame` at each configuration, shape (len(qs), 3)."""
        model, data = self.robot.model, self._data
        out = np.empty((len(qs), 3))
        for k, q in enumerate(qs):
            pin.forwardKinematics(model, data, q)
            out[k] = pin.updateFramePlacement(model, data, self._ee_id).translation
        return out

    def frame_camera(self, *configurations: FloatArray) -> None:
        """Aim the camera so the frames swept by the configurations fill the view.

        Planar robots (joint axes along z, as the paper's) are seen from the top; others
        from the front right, above.
        """
        qs = np.concatenate([np.atleast_2d(c) for c in configurations])
        step = max(1, len(qs) // 200)
        pts = self._frame_positions(qs[::step])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre = 0.5 * (lo + hi)
        half = max(0.5 * float(np.max(hi[:2] - lo[:2])), 0.25 * self._reach(), 1e-3)
        tan = np.tan(np.radians(_VERTICAL_FOV_DEG / 2))
        if self.planar:
            height = _FILL * half / tan
            offset = np.array([0.0, -1e-3 * height, height])  # not exactly above: keeps +y up
        else:
            radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-3)
            direction = np.array([1.0, -1.0, 0.7]) / np.linalg.norm([1.0, -1.0, 0.7])
            offset = radius / np.sin(np.radians(_VERTICAL_FOV_DEG / 2)) * direction  # the sphere fits
        # meshcat 0.3.2's orbit controls look at the world origin and cannot be retargeted:
        # move the drawing so that its centre is there instead.
        self.viewer[ROOT].set_transform(_translation(-centre))
        self.viewer["/Cameras/default"].set_transform(np.eye(4))
        # the camera lives in three.js's y-up world: meshcat (x, y, z) is (x, z, -y) there
        local = [float(offset[0]), float(offset[2]), float(-offset[1])]
        self.viewer["/Cameras/default/rotated/<object>"].set_property("position", local)

    # ---------------------------------------------------------------- drawing
    def _check(self, x: Any, name: str) -> FloatArray:
        arr = np.asarray(x, dtype=float)
        if arr.shape != (self.robot.n,):
            raise DimensionError(f"{name} has shape {arr.shape}, expected ({self.robot.n},)")
        return arr

    def link_colors(self, q: FloatArray, theta: FloatArray) -> list[tuple[float, float, float]]:
        """RGB of each visual geometry, coloured by the spring deflection of its joint.

        The geometry's base colour is blended towards :data:`DEFLECTION_COLOR` by
        |theta_i - q_i| / deflection_limit_i of the joint i that carries it (clipped to 1);
        geometry fixed to the world keeps its base colour.
        """
        limit = self.robot.params.deflection_limit
        ratio = np.clip(np.abs(np.asarray(theta) - np.asarray(q)) / limit, 0.0, 1.0)
        out = []
        red = np.array(DEFLECTION_COLOR)
        for geom, base in zip(self.visual_model.geometryObjects, self._base_colors, strict=True):
            jid = geom.parentJoint
            s = float(ratio[self.robot.model.joints[jid].idx_v]) if jid > 0 else 0.0
            out.append(_rgb((1 - s) * np.array(base) + s * red))
        return out

    def draw_desired_path(self, q_d: FloatArray) -> None:
        """Draw the end-effector path of the desired trajectory q_d (T, n) as a line."""
        if self.show_desired is False or len(q_d) < 2:
            return
        step = max(1, len(q_d) // 2000)
        pts = self.ee_positions(np.asarray(q_d)[::step]).T.astype(np.float32)
        r, g, b, _ = self.desired_color
        color = int(r * 255) << 16 | int(g * 255) << 8 | int(b * 255)
        self.viewer[f"{ROOT}/desired_path"].set_object(
            mg.Line(mg.PointsGeometry(pts), mg.LineBasicMaterial(color=color, linewidth=2)))

    def display(self, q: Any, theta: Any, q_d: Any = None) -> None:
        """Show the links at q [rad], the motor ghost at theta [rad], the desired robot at q_d."""
        q, theta = self._check(q, "q"), self._check(theta, "theta")
        self.links.display(q)
        self.motors.display(theta)
        if self.desired is not None and q_d is not None:
            self.desired.display(self._check(q_d, "q_d"))
        if self.deflection_colors:
            for geom, rgb in zip(self.visual_model.geometryObjects, self.link_colors(q, theta),
                                 strict=True):
                self.viewer[self.links.getViewerNodeName(geom, pin.GeometryType.VISUAL)
                            ].set_property("color", [*rgb, 1.0])

    def legend(self, desired: bool = True) -> list[tuple[str, tuple[float, float, float, float]]]:
        """The legend of a page: (label, RGBA) of every kind of thing drawn.

        Args:
            desired: Whether the motion has a desired trajectory (drawn as configured by
                ``show_desired``).
        """
        link = self.link_color if self.link_color is not None else (0.55, 0.55, 0.55, 1.0)
        entries = [("links q" if self.link_color is not None else "links q (model colours)", link),
                   ("motor ghost θ (motor positions)", self.ghost_color)]
        if self.deflection_colors:
            entries.append(("link red: spring deflection |θ - q| at its limit", (*DEFLECTION_COLOR, 1.0)))
        if desired and self.show_desired in ("trace", "robot"):
            entries.append(("desired path of q_d (end effector)", (*self.desired_color[:3], 1.0)))
        if desired and self.desired is not None:
            entries.append(("desired robot at q_d", self.desired_color))
        return entries

    # ---------------------------------------------------------------- runs
    @staticmethod
    def _samples(result: RunResult, fps: float,
                 speed: float) -> tuple[FloatArray, dict[str, FloatArray]]:
        if not np.isfinite(fps) or fps <= 0:
            raise ParameterError(f"fps={fps!r} must be a positive number of frames per second")
        if not np.isfinite(speed) or speed <= 0:
            raise ParameterError(f"speed={speed!r} must be positive (1.0 = real time)")
        t = np.asarray(result.t, float)
        if len(t) < 2:
            raise ConfigurationError(
                f"the run has {len(t)} samples; at least 2 are needed to animate")
        frames = int(round((t[-1] - t[0]) * fps / speed))
        times = np.minimum(t[0] + np.arange(frames + 1) * speed / fps, t[-1])
        series = {"q": result.q, "theta": result.theta}
        if result.desired is not None:
            series["q_d"] = result.desired.q_d

        def interp(x: FloatArray) -> FloatArray:
            return np.stack([np.interp(times, t, x[:, i]) for i in range(x.shape[1])], axis=1)

        return times, {k: interp(np.asarray(v, float)) for k, v in series.items()}

    def _prepare(self, result: RunResult) -> None:
        qs = [result.q, result.theta]
        if result.desired is not None:
            qs.append(result.desired.q_d)
            self.draw_desired_path(result.desired.q_d)
        self.frame_camera(*qs)

    def play(self, result: RunResult, speed: float = 1.0, fps: float = 30.0) -> None:
        """Play a run in the live viewer in real time (scaled by ``speed``)."""
        times, s = self._samples(result, fps, speed)
        self._prepare(result)
        start = time.monotonic()
        for k in range(len(times)):
            self.display(s["q"][k], s["theta"][k], s["q_d"][k] if "q_d" in s else None)
            lag = start + k / fps - time.monotonic()
            if lag > 0:
                time.sleep(lag)

    def record(self, result: RunResult, fps: float = 30.0,
               speed: float = 1.0) -> meshcat.animation.Animation:
        """Record a run as a meshcat animation (one key frame per 1/fps of page time).

        Frame k shows the run at t_0 + k speed/fps; the page plays it in (t_end - t_0)/speed
        seconds.
        """
        times, s = self._samples(result, fps, speed)
        self._prepare(result)
        anim = meshcat.animation.Animation(default_framerate=fps)
        robots = [(self.links, "q"), (self.motors, "theta")]
        if self.desired is not None and "q_d" in s:
            robots.append((self.desired, "q_d"))
        for k in range(len(times)):
            frame = anim.at_frame(self.viewer, k)
            for viz, key in robots:
                self._record_placements(viz, s[key][k], frame)
            if self.deflection_colors:
                for geom, rgb in zip(self.visual_model.geometryObjects,
                                     self.link_colors(s["q"][k], s["theta"][k]), strict=True):
                    if geom.parentJoint > 0 and not geom.meshPath.lower().endswith(".dae"):
                        node = self.links.getViewerNodeName(geom, pin.GeometryType.VISUAL)
                        frame[node]["<object>"].set_property("material.color", "color", list(rgb))
        return anim

    def _record_placements(self, viz: MeshcatVisualizer, q: FloatArray, frame: Any) -> None:
        model = self.robot.model
        pin.forwardKinematics(model, viz.data, q)
        pin.updateGeometryPlacements(model, viz.data, viz.visual_model, viz.visual_data)
        for gid, geom in enumerate(viz.visual_model.geometryObjects):
            if geom.parentJoint == 0:
                continue  # fixed to the world: placed once by display()
            T = applyScalingOnHomegeneousTransform(viz.visual_data.oMg[gid].homogeneous,
                                                   geom.meshScale)
            frame[viz.getViewerNodeName(geom, pin.GeometryType.VISUAL)].set_transform(T)

    def export_html(self, result: RunResult, path: str | Path, fps: float = 30.0,
                    speed: float = 1.0) -> Path:
        """Write one standalone page that plays the run in any browser, no server needed.

        The page is meshcat's ``static_html`` after ``set_animation``, with its scene replayed
        in order (objects, properties, transforms, then the animation) and a hidden element
        ``#sea-pin-info`` recording what the page did: ``data-animation-duration`` (the
        duration [s] three.js parsed), ``data-animation-clips``, ``data-errors`` (commands
        the viewer rejected, a JSON list) and ``data-time`` (the run time [s] shown).
        Always visible on the page: a legend (``#sea-pin-legend``, :meth:`legend`) and a bar
        with play/pause, a time slider (``#sea-pin-time``) and a readout of the run's time
        (``#sea-pin-readout``, "t = 1.234 s / 2.000 s").

        Returns:
            The path written.
        """
        anim = self.record(result, fps=fps, speed=speed)
        self.display(result.q[0], result.theta[0],
                     None if result.desired is None else result.desired.q_d[0])
        self.viewer.set_animation(anim, play=True, repetitions=1)
        t = np.asarray(result.t, float)
        bar = overlay(self.legend(result.desired is not None), t[0], t[-1], speed, fps)
        page = standalone(self.viewer.static_html(), bar)
        out = Path(path)
        if out.parent and not out.parent.is_dir():
            raise RobotFileError(
                f"folder '{out.parent}' of the page does not exist; create it first")
        out.write_text(page, encoding="utf-8")
        return out

    # ---------------------------------------------------------------- any motion
    def draw_path(self, name: str, qs: Any, color: Sequence[float] = DESIRED_COLOR) -> None:
        """Draw the end-effector positions of the configurations ``qs`` (T, n) [rad] as a line.

        Args:
            name: Node below the sea_pin root (replaced if it exists).
            qs: Configurations, in the order the line joins them.
            color: RGB or RGBA of the line (alpha is not used by meshcat lines).
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        if qs.shape[1] != self.robot.n:
            raise DimensionError(f"qs has shape {qs.shape}, expected (T, {self.robot.n})")
        r, g, b, _ = rgba(color, "color")
        pts = self.ee_positions(qs).T.astype(np.float32)
        self.viewer[f"{ROOT}/{name}"].set_object(mg.Line(
            mg.PointsGeometry(pts),
            mg.LineBasicMaterial(color=int(r * 255) << 16 | int(g * 255) << 8 | int(b * 255), linewidth=2)))

    def record_motion(self, t: Any, q: Any, theta: Any, fps: float = 30.0,
                      speed: float = 1.0) -> meshcat.animation.Animation:
        """Record any motion given as arrays: the links at q, the motor ghost at theta.

        Like :meth:`record`, for motions that are not a run (e.g. a family of periodic orbits):
        frame k shows the motion at t_0 + k speed/fps, linearly interpolated, and the camera is
        framed on every configuration drawn.

        Args:
            t: Times [s], shape (T,), increasing.
            q: Link positions [rad], shape (T, n).
            theta: Motor positions [rad], shape (T, n).
            fps: Frames per second of page time.
            speed: Playback speed (1 = real time, below 1 = slow motion).
        """
        if not np.isfinite(fps) or fps <= 0:
            raise ParameterError(f"fps={fps!r} must be a positive number of frames per second")
        if not np.isfinite(speed) or speed <= 0:
            raise ParameterError(f"speed={speed!r} must be positive (1.0 = real time)")
        t = np.asarray(t, dtype=float)
        series = {"q": np.asarray(q, dtype=float), "theta": np.asarray(theta, dtype=float)}
        if t.ndim != 1 or len(t) < 2 or np.any(np.diff(t) <= 0):
            raise ConfigurationError(
                f"t must be at least 2 increasing times; got shape {t.shape}")
        for key, x in series.items():
            if x.shape != (len(t), self.robot.n):
                raise DimensionError(f"{key} has shape {x.shape}, expected ({len(t)}, {self.robot.n})")
        times = np.minimum(t[0] + np.arange(int(round((t[-1] - t[0]) * fps / speed)) + 1) * speed / fps,
                           t[-1])
        frames = {key: np.stack([np.interp(times, t, x[:, i]) for i in range(x.shape[1])], axis=1)
                  for key, x in series.items()}
        self.frame_camera(series["q"], series["theta"])
        anim = meshcat.animation.Animation(default_framerate=fps)
        for k in range(len(times)):
            frame = anim.at_frame(self.viewer, k)
            self._record_placements(self.links, frames["q"][k], frame)
            self._record_placements(self.motors, frames["theta"][k], frame)
        return anim

    def export_motion_html(self, t: Any, q: Any, theta: Any, path: str | Path, fps: float = 30.0,
                           speed: float = 1.0) -> Path:
        """Write one standalone page playing a motion given as arrays (see :meth:`record_motion`).

        The page is built as in :meth:`export_html` (same ``#sea-pin-info`` element, legend
        of the links and the motor ghost, and time bar).

        Returns:
            The path written.
        """
        anim = self.record_motion(t, q, theta, fps=fps, speed=speed)
        self.display(np.asarray(q, dtype=float)[0], np.asarray(theta, dtype=float)[0])
        self.viewer.set_animation(anim, play=True, repetitions=1)
        out = Path(path)
        if out.parent and not out.parent.is_dir():
            raise RobotFileError(
                f"folder '{out.parent}' of the page does not exist; create it first")
        t = np.asarray(t, dtype=float)
        bar = overlay(self.legend(desired=False), t[0], t[-1], speed, fps)
        out.write_text(standalone(self.viewer.static_html(), bar), encoding="utf-8")
        return out


class _Visualizer(MeshcatVisualizer):
    """Pinocchio's MeshcatVisualizer, optionally drawing mesh files as plain triangle meshes."""

    def __init__(self, *args: Any, flat_meshes: bool, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.flat_meshes = flat_meshes

    def loadMeshFromFile(self, geometry_object: pin.GeometryObject) -> Any:
        """The mesh as loaded by Pinocchio (a single-material triangle mesh) when flat."""
        geometry = geometry_object.geometry
        # the loaded vertices already carry meshScale, which display() applies once more
        unscaled = np.allclose(geometry_object.meshScale, 1.0)
        if self.flat_meshes and unscaled and hasattr(geometry, "num_tris"):
            return loadMesh(geometry)
        return super().loadMeshFromFile(geometry_object)


def _revolute_axis(model: pin.Model, jid: int) -> FloatArray:
    name = model.joints[jid].shortname()
    if name == "JointModelRX":
        return np.array([1.0, 0.0, 0.0])
    if name == "JointModelRY":
        return np.array([0.0, 1.0, 0.0])
    if name == "JointModelRZ":
        return np.array([0.0, 0.0, 1.0])
    return np.array(model.joints[jid].extract().axis, float)


def _translation(p: Sequence[float]) -> FloatArray:
    T = np.eye(4)
    T[:3, 3] = p
    return T
