"""The documentation site: built with warnings as errors, then read back in headless Chromium.

The build is ``bash scripts/docs.sh --no-install``, the command of ``scripts/docs.sh`` less its
install step (``scripts/test.sh`` installs the ``docs`` extra). It is incremental: after a
``scripts/docs.sh`` earlier in the same run (CI's ``.ci/run`` does that first) it only checks
that nothing changed, in seconds; on a fresh tree it is the whole build, a few minutes. So the
pages read here are always those of the current sources, never a stale copy.

Chromium is driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``: JSON
messages separated by NUL bytes on file descriptors 3 and 4), which needs no client library.
Every page's console errors, uncaught exceptions and failed loads (its iframes' included) are
collected. The screenshots go to ``docs/_build/screenshots/`` for a person to look at.
"""

from __future__ import annotations

import base64
import html
import importlib.util
import io
import json
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
HTML = ROOT / "docs" / "_build" / "html"
SHOTS = ROOT / "docs" / "_build" / "screenshots"
CHROMIUM = "/usr/bin/chromium"
VIEWPORT = (1280, 900)
#: Saturated pixels a meshcat view must show: the robots are coloured (the ghost orange),
#: meshcat's background and grid are grey.
MIN_ROBOT_PIXELS = 500
#: Non-background pixels a plot or page must show.
MIN_CONTENT_PIXELS = 5000

pytestmark = [pytest.mark.browser, pytest.mark.slow]


# ------------------------------------------------------------------------ the build
@pytest.fixture(scope="module")
def site() -> Path:
    missing = [m for m in ("sphinx", "myst_nb", "furo", "sphinxarg") if importlib.util.find_spec(m) is None]
    if missing:
        pytest.fail(f"the docs extra is not installed (no {missing}): run `bash scripts/docs.sh` "
                    "or `pip install -e '.[docs]'`; the documentation tests must run")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    env["PYTHON"] = sys.executable
    proc = subprocess.run(["bash", str(ROOT / "scripts" / "docs.sh"), "--no-install"], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=900, check=False)
    assert proc.returncode == 0, (f"the docs build failed (exit {proc.returncode}):\n"
                                  f"{proc.stdout[-4000:]}\n{proc.stderr[-6000:]}")
    assert (HTML / "index.html").is_file()
    SHOTS.mkdir(parents=True, exist_ok=True)
    return HTML


# --------------------------------------------------------------- Chromium over a pipe
class DevTools:
    """A headless Chromium and one page of it, driven over ``--remote-debugging-pipe``."""

    def __init__(self, profile: Path) -> None:
        if not Path(CHROMIUM).is_file():
            pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium (apt-get install "
                        "chromium); the browser tests must run")
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()
        args = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                "--disable-quic", f"--user-data-dir={profile}", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--enable-webgl", "--ignore-gpu-blocklist",
                "--hide-scrollbars", "--remote-debugging-pipe", "about:blank"]
        # the protocol wants its pipe on fds 3 (commands) and 4 (answers): bash maps them
        self.proc = subprocess.Popen(
            ["bash", "-c", f'exec "$0" "$@" 3<&{to_browser_r} 4>&{from_browser_w}', *args],
            pass_fds=(to_browser_r, from_browser_w), stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable", session=True)
        width, height = VIEWPORT
        self.call("Emulation.setDeviceMetricsOverride", session=True, width=width, height=height,
                  deviceScaleFactor=1, mobile=False)

    def close(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait()
        os.close(self._to_browser)
        os.close(self._from_browser)

    def _read(self, timeout: float) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._from_browser], [], [], left)[0]:
                raise TimeoutError("chromium did not answer")
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed its DevTools pipe")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def call(self, method: str, session: bool = False, timeout: float = 60.0, **params: Any) -> Any:
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params}
        if session:
            message["sessionId"] = self.session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        while True:
            answer = self._read(timeout)
            if answer.get("id") == self._next_id:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer.get("result", {})
            self.events.append(answer)

    def wait_for(self, method: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not any(e.get("method") == method for e in self.events):
            self.events.append(self._read(max(deadline - time.monotonic(), 0.01)))

    def evaluate(self, expression: str) -> Any:
        result = self.call("Runtime.evaluate", session=True, expression=expression,
                           returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression!r}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def open(self, page: Path, settle: float = 2.0) -> None:
        """Load ``page`` and wait until its images and iframes have loaded."""
        self.events.clear()
        self.call("Page.navigate", session=True, url=page.resolve().as_uri())
        self.wait_for("Page.loadEventFired", timeout=90)
        self.evaluate("Promise.all([...document.images].map(i => i.decode().catch(() => null)))")
        time.sleep(settle)  # let the meshcat views draw their first frames

    def scroll_to(self, selector: str, index: int) -> dict[str, float]:
        """Scroll element ``index`` of ``selector`` to the top; its box in the viewport [px]."""
        return self.evaluate(
            f"(() => {{ const e = document.querySelectorAll({json.dumps(selector)})[{index}];"
            " window.scrollTo({top: e.getBoundingClientRect().top + window.scrollY - 10,"
            " behavior: 'instant'});"  # the theme scrolls smoothly, which would take time
            " const r = e.getBoundingClientRect();"
            " return {x: r.left, y: r.top, width: r.width, height: r.height}; })()")

    def screenshot(self, png: Path) -> np.ndarray:
        """The viewport as an RGB array (0-255), also written to ``png``."""
        import matplotlib.image

        data = base64.b64decode(self.call("Page.captureScreenshot", session=True, format="png")["data"])
        png.write_bytes(data)
        return (matplotlib.image.imread(io.BytesIO(data), format="png")[..., :3] * 255).astype(int)

    def problems(self) -> list[str]:
        """Console errors, uncaught exceptions and failed loads since the last :meth:`open`."""
        out = []
        for event in self.events:
            method, params = event.get("method"), event.get("params", {})
            if method == "Runtime.exceptionThrown":
                details = params["exceptionDetails"]
                text = details.get("exception", {}).get("description") or details.get("text")
                out.append(f"exception: {text} ({details.get('url', '')})")
            elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
                args = " ".join(str(a.get("value", a.get("description", ""))) for a in params["args"])
                out.append(f"console.{params['type']}: {args}")
            elif method == "Log.entryAdded" and params["entry"]["level"] == "error":
                entry = params["entry"]
                out.append(f"{entry['source']}: {entry['text']} ({entry.get('url', '')})")
        return out


@pytest.fixture(scope="module")
def browser(site: Path, tmp_path_factory: pytest.TempPathFactory):
    devtools = DevTools(tmp_path_factory.mktemp("chromium-profile"))
    try:
        yield devtools
    finally:
        devtools.close()


# ----------------------------------------------------------------------- pixel tests
def content_pixels(img: np.ndarray) -> int:
    """Pixels that differ from the page's white background."""
    return int(np.sum(np.abs(img - 255).max(axis=-1) > 40))


def robot_pixels(img: np.ndarray) -> int:
    """Saturated pixels: the coloured robots of a meshcat view (its background is grey)."""
    return int(np.sum(img.max(axis=-1) - img.min(axis=-1) > 80))


def check_images(browser: DevTools, name: str) -> int:
    """Every image of the page decoded and drawn; returns how many there are."""
    images = browser.evaluate(
        "[...document.querySelectorAll('article img')].map(i => "
        "({src: i.getAttribute('src'), ok: i.complete && i.naturalWidth > 0}))")
    broken = [i["src"] for i in images if not i["ok"]]
    assert not broken, f"{name}: images that did not load: {broken}"
    for k in range(len(images)):
        box = browser.scroll_to("article img", k)
        img = browser.screenshot(SHOTS / f"{name}-img{k}.png")
        y0, x0 = max(int(box["y"]), 0), max(int(box["x"]), 0)
        region = img[y0:y0 + int(box["height"]), x0:x0 + int(box["width"])]
        assert content_pixels(region) > min(MIN_CONTENT_PIXELS, region.size // 30), \
            f"{name}: image {images[k]['src']} is blank on screen"
    return len(images)


def check_meshcat_views(browser: DevTools, name: str) -> int:
    """Every iframe of the page shows a drawn robot; returns how many there are."""
    count = browser.evaluate("document.querySelectorAll('article iframe').length")
    for k in range(count):
        box = browser.scroll_to("article iframe", k)
        time.sleep(1.5)  # a scrolled-in WebGL view draws on its next animation frames
        img = browser.screenshot(SHOTS / f"{name}-meshcat{k}.png")
        y0, x0 = max(int(box["y"]), 0), max(int(box["x"]), 0)
        region = img[y0:y0 + int(box["height"]), x0:x0 + int(box["width"])]
        assert region.size and region.std() > 5, f"{name}: meshcat view {k} is blank"
        assert robot_pixels(region) > MIN_ROBOT_PIXELS, f"{name}: meshcat view {k} shows no robot"
    return count


def built_notebooks(site: Path) -> list[Path]:
    sources = sorted((ROOT / "notebooks").glob("*.ipynb"))
    assert sources, "no notebooks in notebooks/"
    pages = [site / "notebooks" / f"{nb.stem}.html" for nb in sources]
    missing = [p.name for p in pages if not p.is_file()]
    assert not missing, f"notebooks without a page: {missing}"
    return pages


# ------------------------------------------------------------------------------ tests
def test_index_renders(site, browser):
    browser.open(site / "index.html")
    img = browser.screenshot(SHOTS / "index.png")
    assert not browser.problems(), browser.problems()
    assert img.std() > 10 and content_pixels(img) > MIN_CONTENT_PIXELS, "blank index page"
    assert check_images(browser, "index") >= 1  # the Fig. 7 analogue
    nav = browser.evaluate("[...document.querySelectorAll('.sidebar-tree a')].map(a => a.textContent)")
    for entry in ("Method", "Notebooks", "Architecture", "Command line", "API reference"):
        assert any(entry in text for text in nav), f"{entry!r} missing from the navigation {nav}"


def test_every_notebook_page_has_its_outputs_and_renders(site, browser):
    plots = views = 0
    for page in built_notebooks(site):
        browser.open(page)
        browser.screenshot(SHOTS / f"{page.stem}.png")
        outputs = browser.evaluate("document.querySelectorAll('.cell_output').length")
        assert outputs > 0, f"{page.name}: no cell outputs (was the notebook executed?)"
        errors = browser.evaluate("document.querySelectorAll('.cell_output .output.traceback').length")
        assert errors == 0, f"{page.name}: a cell shows a traceback"
        plots += check_images(browser, page.stem)
        views += check_meshcat_views(browser, page.stem)
        assert not browser.problems(), f"{page.name}: {browser.problems()}"
    assert plots >= 1 and views >= 1, (plots, views)


def test_notebook_page_screenshot_shows_a_plot_and_a_meshcat_view(site, browser):
    # 03: the Fig. 6 panels (plots) and the meshcat view of that run in one page
    page = site / "notebooks" / "03_simulation_study.html"
    browser.open(page)
    first = browser.screenshot(SHOTS / "notebook.png")
    assert content_pixels(first) > MIN_CONTENT_PIXELS
    assert check_images(browser, "notebook-03") >= 2
    assert check_meshcat_views(browser, "notebook-03") >= 1
    shutil.copy(SHOTS / "notebook-03-meshcat0.png", SHOTS / "meshcat.png")
    assert not browser.problems(), browser.problems()


def test_reproduction_page_shows_report_figures_and_animation(site, browser):
    browser.open(site / "reproduction.html")
    text = browser.evaluate("document.querySelector('article').innerText")
    assert "Paper vs sea_pin" in text and "1.50" in text  # the report's table, the paper's alpha
    assert check_images(browser, "reproduction") >= 4  # Fig. 4-5, 6 (two), 7
    assert check_meshcat_views(browser, "reproduction") >= 1
    assert not browser.problems(), browser.problems()


def test_method_and_reference_pages_render_without_errors(site, browser):
    for page in ("method.html", "cli.html", "parameters.html", "api/index.html"):
        browser.open(site / page, settle=0.5)
        img = browser.screenshot(SHOTS / f"{page.replace('/', '-')[:-5]}.png")
        assert content_pixels(img) > MIN_CONTENT_PIXELS, f"{page} is blank"
        assert not browser.problems(), f"{page}: {browser.problems()}"
    # MathJax (served from _static, no network) typeset the Method page's equations
    browser.open(site / "method.html", settle=1.0)
    assert browser.evaluate("document.querySelectorAll('mjx-container').length") > 10


def test_every_public_name_and_subcommand_is_documented(site):
    import sea_pin
    from sea_pin import cli

    # the inventory other projects link against: four header lines, then zlib-compressed
    raw = (site / "objects.inv").read_bytes()
    header = raw.split(b"\n", 4)
    assert header[0] == b"# Sphinx inventory version 2"
    entries = {line.split(" ", 2)[0] + " " + line.split(" ", 2)[1]
               for line in zlib.decompress(header[4]).decode().splitlines()}
    for name in sea_pin.__all__:
        kind = "py:exception" if isinstance(getattr(sea_pin, name), type) and issubclass(
            getattr(sea_pin, name), BaseException) else None
        assert any(e.startswith(f"sea_pin.{name} py:") for e in entries), f"sea_pin.{name}"
        if kind:
            assert f"sea_pin.{name} {kind}" in entries
        assert (site / "api" / "generated" / f"sea_pin.{name}.html").is_file(), name
    cli_page = html.unescape(re.sub(r"<[^>]+>", "", (site / "cli.html").read_text(encoding="utf-8")))
    sub = next(a for a in cli.build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    for command in sub.choices:
        assert f"sea-pin {command}" in cli_page, f"sub-command {command} missing from cli.html"
