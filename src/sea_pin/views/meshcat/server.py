"""The meshcat server of a view: started on 127.0.0.1 only, stopped cleanly.

Meshcat's own server (``meshcat.Visualizer()``) binds its web port on all interfaces;
:func:`start_server` starts the same server bound to 127.0.0.1 only, in its own session, and
:func:`stop_server` ends it (SIGTERM, then a kill after :data:`STOP_TIMEOUT` seconds).
"""

from __future__ import annotations

import subprocess
import sys
import time
import warnings

with warnings.catch_warnings():
    # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.filterwarnings("ignore", "zmq.eventloop.ioloop is deprecated", DeprecationWarning)
    import meshcat
    import meshcat.visualizer

from ...errors import ConfigurationError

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


def start_server(timeout: float = 20.0) -> meshcat.Visualizer:
    """Start a meshcat server on 127.0.0.1 (zmq and web) and connect a visualizer to it.

    Ports are meshcat's defaults (zmq 6000, web 7000) or the next free ones.
    Close it with :func:`stop_server` (or :meth:`~sea_pin.views.meshcat.viewer.SeaViewer.close`).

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

