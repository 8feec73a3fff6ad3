"""Tests of sea_pin.views.meshcat: the scene sent to meshcat, the loopback server, and the
standalone page rendered by headless Chromium.

How the page is read back: the page replays meshcat commands embedded as base64 msgpack
(``scene_commands`` decodes them, so the animation's key frames can be read in Python), and
the page itself writes what three.js parsed (``viewer.animator.duration``) into a hidden
``#sea-pin-info`` element, read with ``chromium --dump-dom``.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import psutil
import pytest

from sea_pin.cli.view import add_arguments, run
from sea_pin.dynamics.model import SeaRobot
from sea_pin.dynamics.parameters import SeaParameters
from sea_pin.dynamics.schedule import DampingSchedule
from sea_pin.engine.results import RunResult
from sea_pin.errors import ParameterError, RobotFileError, RobotModelError
from sea_pin.io import save_run
from sea_pin.studies.experiment import Experiment, run_experiment
from sea_pin.views import meshcat as visualization
from sea_pin.views.meshcat import (
    DEFLECTION_COLOR,
    SeaViewer,
    animation_duration,
    export_result_html,
    scene_commands,
    start_server,
    stop_server,
    view_result,
)

CHROMIUM = "/usr/bin/chromium"
LINK_RGBA = (0.1, 0.2, 0.9, 1.0)  # saturated blue: easy to find in a screenshot
GHOST_RGBA = (1.0, 0.5, 0.0, 0.4)  # translucent orange
FPS = 30.0
# the paper-hw excite -> sustain run; a long sustain keeps it oscillating to the end
SUSTAIN = DampingSchedule.excite_sustain_stop(amplitude=0.15, sustain_periods=100)


meshcat = visualization.viewer.meshcat  # the meshcat package, as the viewer imported it


class RecordingWindow:
    """A stand-in for meshcat's ViewerWindow that keeps every command instead of sending it."""

    web_url = "http://127.0.0.1:0/static/"

    def __init__(self) -> None:
        self.commands: list[dict] = []

    def send(self, command) -> None:
        self.commands.append(command.lower())


@pytest.fixture(scope="module")
def robot() -> SeaRobot:
    return Experiment(robot="paper-hw").load_robot()


@pytest.fixture(scope="module")
def result() -> RunResult:
    return run_experiment(Experiment(robot="paper-hw", duration=2.0, schedule=SUSTAIN))


def recording_viewer(robot: SeaRobot, **options) -> tuple[SeaViewer, RecordingWindow]:
    window = RecordingWindow()
    return SeaViewer(robot, viewer=meshcat.Visualizer(window=window), **options), window


def chromium(*args: str, tmp: Path, output: Path | None = None, timeout: float = 60.0) -> str:
    """Run headless Chromium; returns its stdout.

    Chromium now and then writes its output and then does not exit: after ``timeout`` its
    process group is killed, and the run counts if ``output`` (when given) was written.
    """
    if not Path(CHROMIUM).is_file():
        pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium (apt-get install chromium); "
                    "the browser tests must run")
    profile = tmp / f"chromium-profile-{time.monotonic_ns()}"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-quic", f"--user-data-dir={profile}", "--use-angle=swiftshader",
           "--enable-unsafe-swiftshader", "--enable-webgl", "--ignore-gpu-blocklist", *args]
    stdout = profile.with_suffix(".stdout")
    try:
        with stdout.open("wb") as out:
            proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.DEVNULL,
                                    start_new_session=True)
            try:
                code = proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                if output is None or not output.is_file():
                    pytest.fail(f"chromium did not finish in {timeout} s: {' '.join(cmd)}")
                code = 0
        assert code == 0, f"chromium exited with {code}: {' '.join(cmd)}"
        return stdout.read_text(errors="replace")
    finally:
        shutil.rmtree(profile, ignore_errors=True)
        stdout.unlink(missing_ok=True)


def screenshot(page: Path, png: Path, tmp: Path, budget_ms: int = 4000) -> np.ndarray:
    import matplotlib.image

    chromium(f"--screenshot={png}", "--window-size=800,600", f"--virtual-time-budget={budget_ms}",
             page.resolve().as_uri(), tmp=tmp, output=png)
    return (matplotlib.image.imread(png)[..., :3] * 255).astype(int)


def page_info(page: Path, tmp: Path) -> tuple[dict[str, str], str]:
    dom = chromium("--dump-dom", "--virtual-time-budget=2000", page.resolve().as_uri(), tmp=tmp)
    match = re.search(r'<div id="sea-pin-info"([^>]*)>', dom)
    assert match, "the page did not run its replay script (no #sea-pin-info element)"
    return dict(re.findall(r'data-([a-z-]+)="([^"]*)"', match.group(1))), dom


def blue_pixels(img: np.ndarray) -> int:
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.sum((b > 120) & (b > r + 60) & (b > g + 40)))


def orange_pixels(img: np.ndarray) -> int:
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(np.sum((r > 200) & (r > b + 50) & (g > b + 20) & (g < r - 20)))


# ------------------------------------------------------------------ scene (no server)
def test_scene_holds_link_and_motor_robots_with_ghost_colour(robot):
    viewer, window = recording_viewer(robot, ghost_color=GHOST_RGBA)
    objects = {c["path"] for c in window.commands if c["type"] == "set_object"}
    names = [g.name for g in viewer.visual_model.geometryObjects]
    for root in ("link", "motor"):
        assert {f"/meshcat/sea_pin/{root}/visuals/{n}" for n in names} <= objects
    ghost = [c for c in window.commands if c["type"] == "set_object"
             and c["path"].startswith("/meshcat/sea_pin/motor/visuals/")]
    orange = 255 << 16 | int(0.5 * 255) << 8
    assert len(ghost) == len(names)
    for c in ghost:
        (material,) = c["object"]["materials"]
        assert material["color"] == orange and material["transparent"]
        assert material["opacity"] == pytest.approx(GHOST_RGBA[3])
    links = [c for c in window.commands if c["type"] == "set_object"
             and c["path"].startswith("/meshcat/sea_pin/link/visuals/")]
    assert all(c["object"]["materials"][0]["opacity"] == 1.0 for c in links)
    assert viewer.planar and viewer.ee_frame == "tool"


def test_display_places_links_at_q_and_ghost_at_theta(robot):
    viewer, window = recording_viewer(robot)
    q, theta = np.array([0.3, -0.2]), np.array([0.5, 0.1])
    window.commands.clear()
    viewer.display(q, theta)
    sent = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in window.commands
            if c["type"] == "set_transform"}
    data, gdata = robot.model.createData(), viewer.visual_model.createData()
    gid = viewer.visual_model.getGeometryId("link2_0")
    for root, config in (("link", q), ("motor", theta)):
        pin.forwardKinematics(robot.model, data, config)
        pin.updateGeometryPlacements(robot.model, data, viewer.visual_model, gdata)
        np.testing.assert_allclose(sent[f"/meshcat/sea_pin/{root}/visuals/link2_0"],
                                   gdata.oMg[gid].homogeneous, atol=1e-12)


def test_top_view_camera_for_planar_robot(robot, result):
    viewer, window = recording_viewer(robot)
    window.commands.clear()
    viewer.frame_camera(result.q, result.theta)
    cam = [c for c in window.commands if c["path"] == "/Cameras/default/rotated/<object>"]
    x, height, z = cam[-1]["value"]
    # looking down the z axis (three.js y is meshcat z), from high enough to see everything
    assert height > 0 and abs(x) < 1e-12 and abs(z) < 1e-2 * height
    pts = viewer._frame_positions(np.concatenate([result.q, result.theta])[::50])
    half = 0.5 * np.max(pts.max(axis=0)[:2] - pts.min(axis=0)[:2])
    visible = height * np.tan(np.radians(37.5))
    assert half < visible < 1.5 * half  # fills the view with a margin


def test_oblique_camera_keeps_the_swept_frames_in_view():
    from sea_pin.dynamics.robots import load_robot

    ur5 = load_robot("ur5")
    viewer, window = recording_viewer(ur5)
    assert not viewer.planar
    window.commands.clear()
    viewer.frame_camera(ur5.q_star[None])
    (*_, last) = (c for c in window.commands if c["path"] == "/Cameras/default/rotated/<object>")
    camera = np.array(last["value"])
    pts = viewer._frame_positions(ur5.q_star[None])
    radius = 0.5 * np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))
    # the camera looks at the centre of the frames' bounding sphere (moved to the origin) from a
    # distance at which the whole sphere lies inside the vertical field of view (75 deg)
    assert np.linalg.norm(camera) * np.sin(np.radians(37.5)) >= radius * (1 - 1e-12)


def test_deflection_colours(robot):
    viewer, window = recording_viewer(robot, link_color=LINK_RGBA, deflection_colors=True)
    limit = robot.params.deflection_limit
    colours = viewer.link_colors(np.zeros(2), np.array([limit[0], 0.5 * limit[1]]))
    by_name = dict(zip([g.name for g in viewer.visual_model.geometryObjects], colours, strict=True))
    np.testing.assert_allclose(by_name["link1_0"], DEFLECTION_COLOR, atol=1e-12)
    np.testing.assert_allclose(by_name["link2_0"],
                               0.5 * np.array(LINK_RGBA[:3]) + 0.5 * np.array(DEFLECTION_COLOR))
    np.testing.assert_allclose(by_name["base_link_0"], LINK_RGBA[:3])  # fixed to the world
    window.commands.clear()
    viewer.display(np.zeros(2), np.array([2 * limit[0], 0.0]))  # beyond the limit: clipped
    sent = {c["path"]: c["value"] for c in window.commands if c["type"] == "set_property"}
    np.testing.assert_allclose(sent["/meshcat/sea_pin/link/visuals/link1_0"],
                               [*DEFLECTION_COLOR, 1])
    np.testing.assert_allclose(sent["/meshcat/sea_pin/link/visuals/link2_0"], LINK_RGBA)


def test_legend_names_what_the_viewer_draws(robot):
    viewer, _ = recording_viewer(robot, link_color=LINK_RGBA, ghost_color=GHOST_RGBA)
    assert viewer.legend() == [("links q", LINK_RGBA), ("motor ghost θ (motor positions)", GHOST_RGBA),
                               ("desired path of q_d (end effector)", (0.0, 0.65, 0.2, 1.0))]
    without = [label for label, _ in viewer.legend(desired=False)]
    assert without == ["links q", "motor ghost θ (motor positions)"]
    viewer, _ = recording_viewer(robot, show_desired="robot", deflection_colors=True)
    labels = [label for label, _ in viewer.legend()]
    assert labels == ["links q (model colours)", "motor ghost θ (motor positions)",
                      "link red: spring deflection |θ - q| at its limit",
                      "desired path of q_d (end effector)", "desired robot at q_d"]
    viewer, _ = recording_viewer(robot, show_desired=False)
    assert len(viewer.legend()) == 2


def test_record_frames_match_the_run(robot, result):
    viewer, _ = recording_viewer(robot, show_desired="robot")
    anim = viewer.record(result, fps=FPS)
    clip = anim.clips[meshcat.path.Path(("meshcat", "sea_pin", "motor", "visuals", "link2_0"))]
    track = clip.tracks["position"]
    assert track.frames == list(range(int(round(result.t[-1] * FPS)) + 1))
    k = 45  # t = 1.5 s
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, result.theta[int(round(1500))])
    joint2 = data.oMi[2].translation
    # the box of link 2 is centred 0.042 m along the link from joint 2
    tip = joint2 + data.oMi[2].rotation @ np.array([0.042, 0.0, 0.0])
    np.testing.assert_allclose(track.values[k], tip, atol=1e-9)
    paths = {str(p.lower()) for p in anim.clips}
    assert any(p.startswith("/meshcat/sea_pin/desired/") for p in paths)
    assert not any(p.endswith("base_link_0") for p in paths)  # static geometry is not animated


def test_record_animates_deflection_colours(robot, result):
    viewer, _ = recording_viewer(robot, link_color=LINK_RGBA, deflection_colors=True)
    anim = viewer.record(result, fps=FPS)
    path = meshcat.path.Path(("meshcat", "sea_pin", "link", "visuals", "link1_0", "<object>"))
    track = anim.clips[path].tracks["material.color"]
    assert track.jstype == "color" and len(track.frames) == int(round(result.t[-1] * FPS)) + 1
    ratio = abs(result.theta[-1, 0] - result.q[-1, 0]) / robot.params.deflection_limit[0]
    expected = (1 - ratio) * np.array(LINK_RGBA[:3]) + ratio * np.array(DEFLECTION_COLOR)
    np.testing.assert_allclose(track.values[-1], expected, atol=1e-12)
    assert ratio > 0.3  # the last frame is visibly reddened


def test_play_runs_in_real_time_scaled_by_speed(robot, result):
    viewer, window = recording_viewer(robot)
    window.commands.clear()
    start = time.monotonic()
    viewer.play(result, speed=4.0, fps=10.0)  # 2 s run -> 0.5 s, 6 frames
    elapsed = time.monotonic() - start
    moves = [c for c in window.commands if c["type"] == "set_transform"
             and c["path"] == "/meshcat/sea_pin/motor/visuals/link2_0"]
    assert len(moves) == 6
    assert 0.45 < elapsed < 2.0, elapsed


def test_record_rejects_bad_fps(robot, result):
    viewer, _ = recording_viewer(robot)
    with pytest.raises(ParameterError, match="fps=0"):
        viewer.record(result, fps=0)


def test_bad_input_is_rejected_before_a_server_starts(robot):
    children = len(psutil.Process().children())
    with pytest.raises(ParameterError, match=r"ghost_color=\(1\.0, 0\.5\).*RGB or RGBA"):
        SeaViewer(robot, ghost_color=(1.0, 0.5))
    with pytest.raises(ParameterError, match="show_desired='path'"):
        SeaViewer(robot, show_desired="path")
    bare = SeaRobot(robot.model, robot.params, name="bare")
    with pytest.raises(RobotModelError, match="'bare' has no visual geometry"):
        SeaViewer(bare)
    assert len(psutil.Process().children()) == children


def test_ur5_meshes_load_offline_from_example_robot_data():
    import example_robot_data as erd

    wrapper = erd.load("ur5")
    wrapper.model.armature[:] = 0.0
    n = wrapper.model.nv
    params = SeaParameters(stiffness=[500.0] * n, damping=[1.0] * n, motor_inertia=[0.1] * n,
                           gear_ratio=[100.0] * n, deflection_limit=[0.3] * n,
                           torque_limit=[150.0] * n, kp=[1000.0] * n)
    ur5 = SeaRobot(wrapper.model, params, name="ur5", visual_model=wrapper.visual_model)
    viewer, window = recording_viewer(ur5)
    objects = {c["path"]: c["object"] for c in window.commands if c["type"] == "set_object"}
    names = [g.name for g in wrapper.visual_model.geometryObjects]
    assert len(names) == 7
    for name in names:
        # the links keep the .dae files (their contents travel with the scene: no file or
        # network access from the page); the ghost is Pinocchio's loaded triangle mesh, so
        # that its translucent colour applies
        link = objects[f"/meshcat/sea_pin/link/visuals/{name}"]["object"]
        assert link["type"] == "_meshfile_object" and len(link["data"]) > 10_000
        ghost = objects[f"/meshcat/sea_pin/motor/visuals/{name}"]
        (geometry,) = ghost["geometries"]
        assert len(geometry["data"]["attributes"]["position"]["array"].data) > 10_000  # float32
        assert ghost["materials"][0]["opacity"] == pytest.approx(viewer.ghost_color[3])
    assert not viewer.planar and viewer.ee_frame == wrapper.model.frames[-1].name


# ------------------------------------------------------------- live server (loopback)
def test_live_server_listens_on_loopback_only_and_holds_both_robots(robot):
    vis = start_server()
    proc = vis.window.server_proc
    try:
        assert vis.window.zmq_url.startswith("tcp://127.0.0.1:")
        assert vis.url().startswith("http://127.0.0.1:")
        listening = [c.laddr for c in psutil.Process(proc.pid).net_connections(kind="inet")
                     if c.status == psutil.CONN_LISTEN]
        assert len(listening) >= 2 and all(addr.ip == "127.0.0.1" for addr in listening), listening
        with SeaViewer(robot, viewer=vis) as viewer:
            viewer.display(np.array([0.2, 0.1]), np.array([0.4, -0.1]))
            paths = {c["path"] for c in scene_commands(vis.static_html())}
            roots = viewer.root_nodes
        assert set(roots) == {"link", "motor"}
        assert f"{roots['link']}/visuals/link2_0" in paths
        assert f"{roots['motor']}/visuals/link2_0" in paths
        assert proc.poll() is None  # a viewer passed in is left running
    finally:
        stop_server(vis)
    assert proc.poll() is not None


def test_viewer_without_viewer_starts_and_stops_its_own_server(robot):
    with SeaViewer(robot) as viewer:
        proc = viewer.viewer.window.server_proc
        assert viewer.url.startswith("http://127.0.0.1:") and proc.poll() is None
    # asked to stop, the server exits cleanly (a notebook shows no "exit code -9")
    assert proc.returncode == 0


# ------------------------------------------------------------------ the standalone page
@pytest.fixture(scope="module")
def page(robot, result, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("page") / "run.html"
    with SeaViewer(robot, link_color=LINK_RGBA, ghost_color=GHOST_RGBA) as viewer:
        viewer.export_html(result, path, fps=FPS)
    return path


def test_page_animation_duration_equals_the_run(page, result):
    assert abs(animation_duration(page.read_text()) - result.t[-1]) <= 1 / FPS


@pytest.mark.browser
def test_page_renders_both_robots_in_chromium(page, result, tmp_path):
    # the last frame (t = 2 s, held when the animation ends) must show the spring deflection
    deflection = result.theta[-1] - result.q[-1]
    assert abs(deflection[0]) > 0.1, f"the run ends with too small a deflection {deflection} rad"
    img = screenshot(page, tmp_path / "run.png", tmp_path)
    assert img.std() > 10, "blank frame"
    assert blue_pixels(img) > 500, "the links (blue) are not visible"
    assert orange_pixels(img) > 500, "the motor ghost (orange) is not visible"
    # the legend (top left) and the time bar (bottom) are drawn: dark text on the white page
    dark = img.max(axis=-1) < 100
    assert dark[:60, :250].sum() > 100, "no legend"
    assert dark[-30:].sum() > 100, "no time bar"


@pytest.mark.browser
def test_page_reports_the_animation_it_parsed(page, result, tmp_path):
    info, dom = page_info(page, tmp_path)
    assert info["errors"] == "[]", info["errors"]
    # meshcat's animation controls, with the time slider, are in the page
    for control in ("play", "pause", "time"):
        assert f'<span class="property-name">{control}</span>' in dom
    assert abs(float(info["animation-duration"]) - result.t[-1]) <= 1 / FPS
    assert int(info["animation-clips"]) == 4 * 2  # one clip per moving geometry: 4 x (link, motor)
    # sea_pin's own controls, outside meshcat's closed panel: legend, slider and time readout
    legend = re.search(r'<div id="sea-pin-legend">(.*?)</div></div>', dom).group(1)
    assert re.findall(r"</span>([^<]+)", legend) == [
        "links q", "motor ghost θ (motor positions)", "desired path of q_d (end effector)"]
    assert '<input id="sea-pin-time" type="range"' in dom
    readout = re.search(r'<span id="sea-pin-readout">t = ([0-9.]+) s / ([0-9.]+) s</span>', dom)
    assert readout and float(readout.group(2)) == pytest.approx(result.t[-1])
    # the readout shows the player's time to the millisecond (toFixed(3)); the page's info holds it whole
    assert 0.0 < float(readout.group(1)) <= result.t[-1]
    assert float(readout.group(1)) == pytest.approx(float(info["time"]), abs=5e-4 + 1e-12)


@pytest.mark.browser
def test_page_time_slider_seeks_the_run(page, robot, result, tmp_path):
    from test_docs import DevTools  # Chromium over the DevTools pipe

    browser = DevTools(tmp_path / "profile")
    try:
        browser.open(page, settle=0.5)
        state = browser.evaluate(
            "(() => { const s = document.getElementById('sea-pin-time');"
            " s.value = '1'; s.dispatchEvent(new Event('input'));"
            " const node = viewer.scene_tree.find(['meshcat', 'sea_pin', 'motor', 'visuals', 'link2_0']);"
            " const box = document.getElementById('sea-pin-timebar').getBoundingClientRect();"
            " return {readout: document.getElementById('sea-pin-readout').textContent, max: Number(s.max),"
            " playing: viewer.animator.playing, position: node.object.position.toArray(),"
            " bar: [box.top, box.bottom, window.innerHeight]}; })()")
        problems = browser.problems()
    finally:
        browser.close()
    assert problems == []
    assert state["readout"] == "t = 1.000 s / 2.000 s" and not state["playing"]
    assert state["max"] == pytest.approx(animation_duration(page.read_text()))
    top, bottom, height = state["bar"]
    assert 0 < top < bottom <= height  # on screen without opening any control
    # the ghost of link 2 is where the recording puts it at t = 1 s (frame 30)
    viewer, _ = recording_viewer(robot)
    clip = viewer.record(result, fps=FPS).clips[
        meshcat.path.Path(("meshcat", "sea_pin", "motor", "visuals", "link2_0"))]
    np.testing.assert_allclose(state["position"], clip.tracks["position"].values[30], atol=1e-6)


@pytest.mark.browser
@pytest.mark.slow
def test_page_of_a_20_s_run_is_small_and_opens_fast(robot, tmp_path):
    long_run = run_experiment(Experiment(robot="paper-hw", duration=20.0))
    path = export_result_html(long_run, robot, tmp_path / "long.html", fps=FPS)
    size = path.stat().st_size
    assert size < 3_000_000, f"{size} bytes"
    start = time.monotonic()
    img = screenshot(path, tmp_path / "long.png", tmp_path, budget_ms=1000)
    elapsed = time.monotonic() - start
    assert elapsed < 10.0, f"chromium needed {elapsed:.1f} s to render the page"
    assert blue_pixels(img) + orange_pixels(img) > 500
    print(f"20 s run: page {size} bytes, screenshot after {elapsed:.2f} s")


# ------------------------------------------------------------------- entry points
def test_view_result_from_a_result_folder(result, tmp_path):
    folder = save_run(result, tmp_path / "run")
    page = view_result(folder, tmp_path / "view.html", fps=10)
    assert abs(animation_duration(page.read_text()) - result.t[-1]) <= 0.1


def test_cli_run_exports_a_page_from_an_experiment_file(tmp_path, capsys):
    Experiment(robot="paper-hw", duration=0.5).to_toml(tmp_path / "exp.toml")
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args([str(tmp_path / "exp.toml"), "--html", str(tmp_path / "out.html"),
                              "--fps", "20"])
    assert run(args) == 0
    assert abs(animation_duration((tmp_path / "out.html").read_text()) - 0.5) <= 1 / 20
    assert "out.html" in capsys.readouterr().out


def test_cli_rejects_a_path_that_is_neither_experiment_nor_result(tmp_path):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    with pytest.raises(RobotFileError, match="neither an experiment file"):
        run(parser.parse_args([str(tmp_path / "nothing.txt"), "--html", str(tmp_path / "x.html")]))
