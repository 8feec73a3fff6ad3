"""Meshcat views of a run: the links, a translucent "motor ghost" and the desired motion.

The robot is drawn twice with Pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer`:
solid at the link positions q, and as a translucent ghost at the motor positions theta
(both link side, SPEC §1), so the spring deflection theta - q is visible at a glance.
The desired trajectory q_d is drawn as the path of the end effector (a meshcat line) and,
optionally, as a faint third robot. Links can be coloured by their spring deflection
relative to ``robot.params.deflection_limit``.

A run is recorded into a :class:`meshcat.animation.Animation` and exported as ONE
standalone HTML page (meshcat's ``static_html``) that plays in any browser with no
server running; the page shows a legend of what is drawn and a bar with play/pause, a
time slider and the run's time. Meshcat's own server (``meshcat.Visualizer()``) binds its web port on all
interfaces; :func:`start_server` starts the same server bound to 127.0.0.1 only.

This module is not imported by ``import sea_pin`` (meshcat is a heavy optional view).
"""

from __future__ import annotations

import base64
import html as html_lib
import json
import re
import subprocess
import sys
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
    import umsgpack
    from pinocchio.visualize import MeshcatVisualizer
    from pinocchio.visualize.meshcat_visualizer import (
        applyScalingOnHomegeneousTransform,
        loadMesh,
    )

from .._validation import FloatArray
from ..dynamics.model import SeaRobot
from ..dynamics.robots import load_robot
from ..engine.results import RunResult
from ..errors import (
    ConfigurationError,
    DimensionError,
    ParameterError,
    RobotFileError,
    RobotModelError,
)
from ..io import load_run
from ..studies.experiment import Experiment, run_experiment

__all__ = [
    "DEFLECTION_COLOR",
    "DESIRED_COLOR",
    "GHOST_COLOR",
    "STOP_TIMEOUT",
    "SeaViewer",
    "animation_duration",
    "export_result_html",
    "scene_commands",
    "start_server",
    "stop_server",
    "view_result",
]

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

#: Seconds :func:`stop_server` waits for the server to exit after SIGTERM before killing it.
STOP_TIMEOUT = 5.0

# A meshcat server whose tornado web app listens on 127.0.0.1 only (meshcat 0.3.2's
# ``app.listen(port)`` would bind every interface), and that exits with status 0 on SIGTERM
# (Python's default would end it with -15, which reads like a crash).
_LOOPBACK_SERVER = """
import signal
import sys
signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(0))
import tornado.web
_listen = tornado.web.Application.listen
def _loopback_listen(self, port, address="", **kwargs):
    return _listen(self, port, address="127.0.0.1", **kwargs)
tornado.web.Application.listen = _loopback_listen
from meshcat.servers.zmqserver import main
main()
"""


# ---------------------------------------------------------------------------- server
def start_server(timeout: float = 20.0) -> meshcat.Visualizer:
    """Start a meshcat server on 127.0.0.1 (zmq and web) and connect a visualizer to it.

    Ports are meshcat's defaults (zmq 6000, web 7000) or the next free ones.
    Close it with :func:`stop_server` (or :meth:`SeaViewer.close`).

    Args:
        timeout: Seconds to wait for the server to announce its URLs.

    Raises:
        ConfigurationError: The server did not start.
    """
    proc = subprocess.Popen(
        [sys.executable, "-u", "-c", _LOOPBACK_SERVER],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    assert proc.stdout is not None
    urls: dict[str, str] = {}
    deadline = time.monotonic() + timeout
    while len(urls) < 2:
        line = proc.stdout.readline().decode("utf-8").strip()
        key, _, value = line.partition("=")
        if key in ("zmq_url", "web_url"):
            urls[key] = value
        if (not line and proc.poll() is not None) or time.monotonic() > deadline:
            _kill(proc)
            raise ConfigurationError(
                f"the meshcat server did not start (exit code {proc.returncode}); run "
                f"'{sys.executable} -m meshcat.servers.zmqserver' to see why"
            )
    # ViewerWindow.__init__ would open (and leak) a second socket to ask for the URL we know
    window = meshcat.visualizer.ViewerWindow.__new__(meshcat.visualizer.ViewerWindow)
    window.server_proc, window.zmq_url, window.web_url = proc, urls["zmq_url"], urls["web_url"]
    window.connect_zmq()
    return meshcat.Visualizer(window=window)


def _kill(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()


def stop_server(vis: meshcat.Visualizer) -> None:
    """Close the visualizer's zmq socket and end the server process it started (if any).

    The server is asked to stop (SIGTERM, after which it exits with status 0) and killed only
    if it has not exited after :data:`STOP_TIMEOUT` seconds.
    """
    window = vis.window
    socket = getattr(window, "zmq_socket", None)
    if socket is not None and not socket.closed:
        socket.close(linger=0)
    proc = getattr(window, "server_proc", None)
    if proc is not None:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                pass
        _kill(proc)
        window.server_proc = None


# --------------------------------------------------------------------- page content
_FETCH = re.compile(
    r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)\s*'
    r"\.then\(res => res\.arrayBuffer\(\)\)\s*"
    r"\.then\(buffer => viewer\.handle_command_bytearray\(new Uint8Array\(buffer\)\)\);"
)
# The order in which the page replays the scene: objects before the properties that
# recolour them (a property on a group only reaches children that already exist), and
# the animation last (it binds to the objects it animates).
_ORDER = {"set_object": 0, "set_property": 1, "set_transform": 2, "delete": 3, "set_animation": 4}

_REPLAY = """
(function () {
  var commands = %s;
  var errors = [];
  for (var i = 0; i < commands.length; i++) {
    var bin = atob(commands[i]);
    var bytes = new Uint8Array(bin.length);
    for (var j = 0; j < bin.length; j++) { bytes[j] = bin.charCodeAt(j); }
    try { viewer.handle_command_bytearray(bytes); } catch (err) { errors.push(String(err)); }
  }
  var info = document.createElement("div");
  info.id = "sea-pin-info";
  info.style.display = "none";
  info.dataset.commands = String(commands.length);
  info.dataset.errors = JSON.stringify(errors);
  info.dataset.animationDuration = String(viewer.animator.duration);
  info.dataset.animationClips = String(viewer.animator.actions.length);
  document.body.appendChild(info);
})();
"""


# The page's own controls, always visible (meshcat's time slider hides in its closed control
# panel): a legend of what is drawn, and a bar with play/pause, a time slider and a readout
# of the run's time t = t0 + speed * (animation time). ``#sea-pin-info`` gets ``data-time``.
# Both are grey but for the legend's small swatches, so that the robots stay the only large
# coloured areas of a view (what a screenshot test looks for).
_OVERLAY_STYLE = """
<style>
#sea-pin-legend {position: fixed; top: 8px; left: 8px; z-index: 10; padding: 4px 8px;
  background: rgba(255, 255, 255, 0.85); border-radius: 4px; font: 12px sans-serif; color: #222;
  pointer-events: none}
.sea-pin-swatch {display: inline-block; width: 16px; height: 4px; margin-right: 6px;
  vertical-align: middle}
#sea-pin-timebar {position: fixed; left: 0; right: 0; bottom: 0; z-index: 10; display: flex;
  align-items: center; gap: 8px; padding: 4px 8px; background: rgba(255, 255, 255, 0.85);
  font: 12px sans-serif; color: #222}
#sea-pin-time {flex: 1; min-width: 60px; accent-color: #555}
#sea-pin-readout {font-family: monospace; white-space: pre}
</style>
"""

_OVERLAY_BAR = (
    '<div id="sea-pin-timebar"><button id="sea-pin-play" type="button">pause</button>'
    '<input id="sea-pin-time" type="range" min="0" max="0" step="any" value="0" '
    'aria-label="time"><span id="sea-pin-readout"></span></div>'
)

_OVERLAY = """
(function () {
  var cfg = %s;
  var animator = viewer.animator;
  document.body.insertAdjacentHTML("beforeend", cfg.html);
  var slider = document.getElementById("sea-pin-time");
  var readout = document.getElementById("sea-pin-readout");
  var button = document.getElementById("sea-pin-play");
  var info = document.getElementById("sea-pin-info");
  slider.max = String(animator.duration);
  slider.step = String(cfg.step);
  function show() {
    var t = cfg.t0 + cfg.speed * animator.time;
    readout.textContent = "t = " + t.toFixed(3) + " s / " + cfg.t_end.toFixed(3) + " s";
    slider.value = String(animator.time);
    button.textContent = animator.playing ? "pause" : "play";
    info.dataset.time = String(t);
  }
  slider.addEventListener("input", function () {
    var time = Number(slider.value);
    animator.pause();
    animator.seek(time);
    animator.display_progress(time);
    show();
  });
  button.addEventListener("click", function () {
    if (animator.playing) { animator.pause(); } else { animator.play(); }
    show();
  });
  (function tick() { show(); requestAnimationFrame(tick); })();
})();
"""


def _css(color: Sequence[float]) -> str:
    r, g, b, a = _rgba(color, "color")
    return f"rgba({round(255 * r)}, {round(255 * g)}, {round(255 * b)}, {a:g})"


def _overlay(legend: Sequence[tuple[str, Sequence[float]]], t0: float, t_end: float, speed: float,
             fps: float) -> str:
    """The script that adds the legend and the time bar to a page (see ``_OVERLAY``).

    Args:
        legend: (label, RGBA) of every entry.
        t0: First time of the motion [s].
        t_end: Last time of the motion [s].
        speed: Playback speed (run time per page time).
        fps: Frames per second of the animation (one slider step per frame).
    """
    rows = "".join(f'<div><span class="sea-pin-swatch" style="background: {_css(color)}"></span>'
                   f"{html_lib.escape(label)}</div>" for label, color in legend)
    markup = f'{_OVERLAY_STYLE}<div id="sea-pin-legend">{rows}</div>{_OVERLAY_BAR}'
    cfg = {"html": markup, "t0": float(t0), "t_end": float(t_end), "speed": float(speed), "step": 1.0 / fps}
    return _OVERLAY % json.dumps(cfg)


def scene_commands(html: str) -> list[dict[str, Any]]:
    """Decode the meshcat commands embedded in a page, in replay order.

    Reads pages written by :meth:`SeaViewer.export_html` or by meshcat's ``static_html``.

    Returns:
        One dict per command (``type``, ``path`` and the command's payload).
    """
    blobs = [m.group(1) for m in _FETCH.finditer(html)]
    if not blobs:
        match = re.search(r"var commands = (\[.*?\]);", html, re.S)
        blobs = json.loads(match.group(1)) if match else []
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def animation_duration(html: str) -> float:
    """Duration [s] of the animation embedded in a page.

    The last key frame over the clip's fps, as three.js's ``AnimationClip.parse`` computes it.

    Raises:
        ConfigurationError: The page holds no animation.
    """
    anims = [c for c in scene_commands(html) if c["type"] == "set_animation"]
    if not anims:
        raise ConfigurationError("the page holds no meshcat animation; export it with export_html")
    return max(key["time"] / clip["clip"]["fps"]
               for clip in anims[-1]["animations"]
               for track in clip["clip"]["tracks"]
               for key in track["keys"][-1:])


def _standalone(html: str, overlay: str = "") -> str:
    """Replace meshcat's asynchronous ``fetch`` replay by an ordered synchronous one.

    Args:
        html: meshcat's static page.
        overlay: Script run after the replay (the legend and time bar of :func:`_overlay`).
    """
    blobs = [m.group(1) for m in _FETCH.finditer(html)]
    if not blobs:
        raise ConfigurationError(
            "meshcat's static page has an unexpected layout (meshcat 0.3.2 is required)"
        )
    types = [umsgpack.unpackb(base64.b64decode(b))["type"] for b in blobs]
    order = sorted(range(len(blobs)), key=lambda i: _ORDER.get(types[i], 3))
    replay = _REPLAY % json.dumps([blobs[i] for i in order])
    start = _FETCH.search(html)
    assert start is not None
    last = list(_FETCH.finditer(html))[-1]
    return html[: start.start()] + replay + overlay + html[last.end() :]


# ------------------------------------------------------------------------- the viewer
def _rgba(color: Sequence[float], name: str) -> tuple[float, float, float, float]:
    values = [float(c) for c in color]
    if len(values) == 3:
        values.append(1.0)
    if len(values) != 4 or not all(0.0 <= c <= 1.0 for c in values):
        raise ParameterError(
            f"{name}={tuple(color)!r}: expected RGB or RGBA with entries in [0, 1]")
    return values[0], values[1], values[2], values[3]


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
        self.ghost_color = _rgba(ghost_color, "ghost_color")
        self.link_color = None if link_color is None else _rgba(link_color, "link_color")
        self.desired_color = _rgba(desired_color, "desired_color")
        self.show_desired = "trace" if show_desired is True else show_desired
        self.deflection_colors = bool(deflection_colors)
        self.background = _rgb(_rgba(background, "background"))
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
        overlay = _overlay(self.legend(result.desired is not None), t[0], t[-1], speed, fps)
        page = _standalone(self.viewer.static_html(), overlay)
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
        r, g, b, _ = _rgba(color, "color")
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
        overlay = _overlay(self.legend(desired=False), t[0], t[-1], speed, fps)
        out.write_text(_standalone(self.viewer.static_html(), overlay), encoding="utf-8")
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


# ---------------------------------------------------------------------- entry points
def export_result_html(result: RunResult, robot: SeaRobot, path: str | Path,
                       fps: float = 30.0, **viewer_options: Any) -> Path:
    """Export a run to one standalone HTML page (starts and stops a loopback server).

    Args:
        result: The run.
        robot: The robot it ran on.
        path: Page to write.
        fps: Frames per second of the animation.
        **viewer_options: Passed to :class:`SeaViewer`.

    Returns:
        The path written.
    """
    with SeaViewer(robot, **viewer_options) as viewer:
        return viewer.export_html(result, path, fps=fps)


def _load(target: RunResult | str | Path,
          robot: SeaRobot | str | None) -> tuple[RunResult, SeaRobot]:
    if isinstance(target, RunResult):
        result = target
        experiment = result.summary.get("parameters", {}).get("experiment")
    else:
        path = Path(target)
        if path.is_dir():
            if not (path / "trajectory.npz").is_file() or not (path / "summary.json").is_file():
                raise RobotFileError(
                    f"'{path}' is not a result folder: it needs trajectory.npz and summary.json "
                    "(written by 'sea-pin simulate' / sea_pin.io.save_run)")
            result = load_run(path)
            experiment = result.summary.get("parameters", {}).get("experiment")
        elif path.suffix == ".toml":
            exp = Experiment.from_toml(path)
            robot_obj = exp.load_robot() if robot is None else (
                robot if isinstance(robot, SeaRobot) else load_robot(robot))
            return run_experiment(exp, robot=robot_obj), robot_obj
        else:
            raise RobotFileError(
                f"'{path}' is neither an experiment file (.toml) nor a result folder; "
                "check the path")
    if isinstance(robot, SeaRobot):
        return result, robot
    if robot is not None:
        return result, load_robot(robot)
    if experiment is None:
        raise ConfigurationError(
            "the result does not record its experiment (summary['parameters']['experiment']); "
            "pass the robot explicitly (--robot NAME)")
    return result, Experiment.from_mapping(experiment).load_robot()


def view_result(target: RunResult | str | Path, html_path: str | Path,
                robot: SeaRobot | str | None = None, fps: float = 30.0) -> Path:
    """Export a run, a result folder or an experiment file (run first) to a standalone page.

    The robot is ``robot`` if given, else rebuilt from the result's recorded experiment.
    """
    result, robot_obj = _load(target, robot)
    return export_result_html(result, robot_obj, html_path, fps=fps)


