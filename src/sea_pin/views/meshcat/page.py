"""The standalone page of a view: meshcat's static HTML, replayed in order, with a legend and a time bar.

Meshcat's ``static_html`` embeds the scene as base64 msgpack commands fetched asynchronously;
:func:`standalone` replays them synchronously in the order the scene needs, and
:func:`overlay` adds the legend of what is drawn and a bar with play/pause, a time slider and
the run's time. :func:`scene_commands` and :func:`animation_duration` read a page back.
"""

from __future__ import annotations

import base64
import html as html_lib
import json
import re
from collections.abc import Sequence
from typing import Any

import umsgpack

from ...errors import ConfigurationError, ParameterError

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


def rgba(color: Sequence[float], name: str) -> tuple[float, float, float, float]:
    """``color`` as RGBA with entries in [0, 1] (RGB gets alpha 1); ``name`` is its name in errors."""
    values = [float(c) for c in color]
    if len(values) == 3:
        values.append(1.0)
    if len(values) != 4 or not all(0.0 <= c <= 1.0 for c in values):
        raise ParameterError(
            f"{name}={tuple(color)!r}: expected RGB or RGBA with entries in [0, 1]")
    return values[0], values[1], values[2], values[3]


def _css(color: Sequence[float]) -> str:
    r, g, b, a = rgba(color, "color")
    return f"rgba({round(255 * r)}, {round(255 * g)}, {round(255 * b)}, {a:g})"


def overlay(legend: Sequence[tuple[str, Sequence[float]]], t0: float, t_end: float, speed: float,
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

    Reads pages written by :meth:`~sea_pin.views.meshcat.viewer.SeaViewer.export_html` or by
    meshcat's ``static_html``.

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


def standalone(html: str, extra: str = "") -> str:
    """Replace meshcat's asynchronous ``fetch`` replay by an ordered synchronous one.

    Args:
        html: meshcat's static page.
        extra: Script run after the replay (the legend and time bar of :func:`overlay`).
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
    return html[: start.start()] + replay + extra + html[last.end() :]

