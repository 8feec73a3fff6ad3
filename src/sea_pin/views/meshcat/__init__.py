"""Meshcat views of a run: the links, a translucent "motor ghost" and the desired motion.

Four parts: :mod:`.server` (a meshcat server bound to 127.0.0.1, started and stopped),
:mod:`.page` (the standalone HTML page: meshcat's static page replayed in order, with a legend
and a time bar, and reading a page back) and :mod:`.viewer` (:class:`SeaViewer`, which draws
and records a run); :mod:`.export` holds the entry points :func:`export_result_html` and
:func:`view_result`.

This package is not imported by ``import sea_pin`` (meshcat is a heavy optional view).
"""

from .export import export_result_html, load_target, view_result
from .page import animation_duration, scene_commands
from .server import STOP_TIMEOUT, start_server, stop_server
from .viewer import DEFLECTION_COLOR, DESIRED_COLOR, GHOST_COLOR, ROOT, SeaViewer

__all__ = [
    "DEFLECTION_COLOR",
    "DESIRED_COLOR",
    "GHOST_COLOR",
    "ROOT",
    "STOP_TIMEOUT",
    "SeaViewer",
    "animation_duration",
    "export_result_html",
    "load_target",
    "scene_commands",
    "start_server",
    "stop_server",
    "view_result",
]
