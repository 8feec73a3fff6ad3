"""Manners of the ``sea-pin`` parser: defaults in every help, negative values, exit codes."""

import argparse
import re
import sys
import types

import pytest

import sea_pin
from sea_pin import errors
from sea_pin.cli import COMMANDS, NEGATIVE_VALUE, build_parser, main

#: Options whose help does not state a default (none: every option states one).
HELP_WITHOUT_DEFAULT: set[tuple[str, str]] = set()

#: Values that look like options to plain argparse but are numbers or lists of numbers.
NEGATIVE_LOOKING = ("-5,400", "-1e-3", "-1E+30,2", "-.5", "-5:800:8", "-inf", "-Infinity", "-nan", "-5,-6")


def subparser(command: str) -> argparse.ArgumentParser:
    parser = build_parser(command)
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices[command]


def options(command: str) -> list[argparse.Action]:
    return [a for a in subparser(command)._actions if not isinstance(a, argparse._HelpAction)]


def name(action: argparse.Action) -> str:
    return action.option_strings[0] if action.option_strings else action.dest


def takes_no_value(action: argparse.Action) -> bool:
    return action.nargs == 0


def minimal_args(command: str) -> list[str]:
    """Arguments that satisfy the sub-command's required options and positionals."""
    args = [command]
    for a in options(command):
        if a.required and a.option_strings:
            args += [a.option_strings[0], a.choices[0] if a.choices else "1"]
        elif not a.option_strings and a.nargs is None:
            args.append("x")
    return args


def rendered_help(command: str, action: argparse.Action) -> str:
    """The help ``sea-pin COMMAND --help`` prints for ``action``: no invocation, one line."""
    formatter = subparser(command)._get_formatter()
    text = formatter._format_action(action).strip()
    invocation = formatter._format_action_invocation(action)
    assert text.startswith(invocation)
    return " ".join(text[len(invocation):].split())


CASES = [(c, name(a)) for c in COMMANDS for a in options(c)]


@pytest.mark.parametrize(
    ("command", "option"),
    [
        pytest.param(c, o, marks=pytest.mark.xfail(strict=True, reason="help in a file under rewrite"))
        if (c, o) in HELP_WITHOUT_DEFAULT
        else (c, o)
        for c, o in CASES
    ],
)
def test_every_option_states_its_default(command, option):
    action = next(a for a in options(command) if name(a) == option)
    text = rendered_help(command, action)
    assert text, f"{command} {option} has no help"
    if action.required or takes_no_value(action) or (not action.option_strings and action.nargs is None):
        return  # required, a flag, or a required positional: nothing to default
    assert re.search(r"\bdefault\b", text, re.I), f"{command} {option}: {text!r} states no default"
    assert "(default: None)" not in text


def test_the_formatter_adds_defaults_and_no_noise(capsys):
    for command in COMMANDS:
        assert main([command, "--help"]) == 0
        out = capsys.readouterr().out
        assert "default: None" not in out and "(default: False)" not in out
    assert main(["view", "--help"]) == 0
    assert re.search(r"--fps FPS\s+animation frames per second \(default: 30\.0\)", capsys.readouterr().out)
    assert main(["sweep", "--help"]) == 0
    assert "(default 0,1:" in capsys.readouterr().out
    assert main(["reproduce", "--help"]) == 0
    assert "(default 8:" in (out := capsys.readouterr().out) and "(default: 8)" not in out


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"sea-pin {sea_pin.__version__}\n"


@pytest.mark.parametrize("value", NEGATIVE_LOOKING)
def test_negative_looking_values_are_values_for_every_option(value, capsys):
    """No value option of any sub-command reads "-5,400" as an option ("expected one argument")."""
    assert NEGATIVE_VALUE.match(value)
    checked = 0
    for command in COMMANDS:
        for action in options(command):
            if not action.option_strings or takes_no_value(action):
                continue
            argv = [*minimal_args(command), action.option_strings[-1], value]
            try:
                args = build_parser(command).parse_args(argv)
            except SystemExit:
                err = capsys.readouterr().err
                assert "expected one argument" not in err, (command, action.option_strings, err)
                assert err.startswith("sea-pin: error: ") and err.count("\n") == 1, err
            else:
                assert getattr(args, action.dest) is not None
            checked += 1
    assert checked > 20


@pytest.mark.parametrize("text", ["-h", "--help", "-x", "--robot", "-e5", "-infinite", "-nanx"])
def test_options_are_still_options(text):
    assert not NEGATIVE_VALUE.match(text)


def test_negative_stiffness_gets_the_real_validation_message(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--robot", "paper-sim", "--stiffness", "-5,400", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sea-pin: error: stiffness=[-5.0, 400.0]") and err.count("\n") == 1, err
    assert "must be positive" in err
    assert not out.exists()
    assert main(["modes", "--stiffness", "-5,400"]) == 2
    assert "stiffness=[-5.0, 400.0]" in capsys.readouterr().err


# ------------------------------------------------------------------------ exit codes
@pytest.fixture
def failing_command(monkeypatch):
    """A sub-command ``fail`` whose run raises the exception stored in ``box[0]``."""
    box: list[BaseException] = []
    module = types.ModuleType("sea_pin.cli._fail")

    def run(args):
        raise box[0]

    module.add_arguments = lambda parser: None
    module.run = run
    monkeypatch.setitem(sys.modules, "sea_pin.cli._fail", module)
    monkeypatch.setitem(COMMANDS, "fail", ("_fail", "always fails"))
    return box


@pytest.mark.parametrize(
    ("exc", "code"),
    [
        (errors.ParameterError("bad value"), 2),
        (errors.ConfigurationError("bad schedule"), 2),
        (errors.RobotFileError("no such file"), 2),
        (errors.MissingDependencyError("needs dask"), 2),
        (errors.OutputExistsError("exists"), 2),
        (errors.DivergenceError("plant diverged at t=0.1 s", 0.1, [1e9]), 3),
        (errors.GeneratorDivergenceError("the trajectory generator diverged at t=0.1 s", 0.1, [1e6]), 3),
    ],
)
def test_every_error_ends_with_its_class_exit_code_and_one_line(failing_command, capsys, exc, code):
    failing_command.append(exc)
    assert main(["fail"]) == code == exc.exit_code
    assert capsys.readouterr().err == f"sea-pin: error: {exc}\n"


def test_generator_divergence_is_a_divergence_and_a_configuration_error():
    exc = errors.GeneratorDivergenceError("diverged", 0.25, [1.0, 2.0])
    assert isinstance(exc, errors.DivergenceError) and isinstance(exc, errors.ConfigurationError)
    assert isinstance(exc, ArithmeticError) and isinstance(exc, ValueError)
    assert (exc.time, exc.state, exc.exit_code) == (0.25, [1.0, 2.0], 3)


def test_generator_divergence_exits_3(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "--robot", "paper-hw", "--xi", "-50", "--duration", "1", "--out", str(out)])
    assert "trajectory generator diverged" in capsys.readouterr().err
    assert code == 3 and not out.exists()


def test_the_cli_docstring_names_every_command():
    import sea_pin.cli as cli

    assert cli.__doc__ is not None
    missing = [name for name in cli.COMMANDS if f"``{name}``" not in cli.__doc__]
    assert missing == []
