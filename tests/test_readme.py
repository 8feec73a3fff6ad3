"""Keep the README from drifting: its example prints what it says, its commands exist."""

import re
import subprocess
import sys
from pathlib import Path

from sea_pin.dynamics.robots import BUNDLED_ROBOTS, urdf_dir

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _block(after: str, lang: str) -> str:
    section = README[README.index(after):]
    match = re.search(rf"```{lang}\n(.*?)```", section, re.S)
    assert match, f"no ```{lang} block after {after!r}"
    return match.group(1)


def test_example_prints_what_the_readme_shows():
    code = _block("## Example", "python")
    assert len(code.strip().splitlines()) <= 15
    expected = _block("prints", "text")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout == expected


def test_the_two_setup_commands():
    commands = [line.split("#")[0].strip() for line in _block("## Set up and run", "bash").splitlines()]
    commands = [c for c in commands if c]
    venv, *two = commands
    assert re.fullmatch(r"python3? -m venv (\S+) && (source|\.) \1/bin/activate", venv), venv
    assert two == ["pip install -e . && sea-pin reproduce --out out/reproduce", "bash scripts/test.sh"]
    assert f"/{venv.split()[3]}/" in (ROOT / ".gitignore").read_text().splitlines()
    ci = (ROOT / ".ci" / "run").read_text()
    assert all(f"\n{c}\n" in ci for c in two), "CI runs the README's commands as written"
    assert re.search(r'^"\$\{PYTHON:-python3\}" -m venv ', ci, re.M) and "source " in ci
    assert "python -m pytest" in (ROOT / "scripts" / "test.sh").read_text()


def test_bundled_robots_listed_and_present():
    for name, toml in BUNDLED_ROBOTS.items():
        assert f"`{name}`" in README
        assert (urdf_dir() / toml).is_file()
