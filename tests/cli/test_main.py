"""The ``spherekit`` entry point: help with examples, exit codes, the deferred commands, fast start."""

from __future__ import annotations

import subprocess
import sys
import types

import pytest

import spherekit.cli as cli
from spherekit.cli import main

from .helpers import assert_user_error, run_cli

COMMANDS = ["demo", "rotate", "convert-flow", "eval", "viz"]


@pytest.mark.parametrize("command", COMMANDS)
def test_help_exits_0_and_shows_an_example(capsys, command):
    code, out, _ = run_cli(capsys, command, "--help")
    assert code == 0
    assert "examples:" in out and f"spherekit {command}" in out.split("examples:")[1]
    assert "--debug" in out


def test_top_level_help_lists_commands(capsys):
    code, out, _ = run_cli(capsys, "--help")
    assert code == 0
    for command in COMMANDS:
        assert command in out
    assert "examples:" in out


def test_no_command_and_unknown_command(capsys):
    code, _, err = run_cli(capsys)
    assert code == 2 and "usage: spherekit" in err
    code, _, err = run_cli(capsys, "frobnicate")
    assert_user_error(code, err, "invalid choice")


def test_version(capsys):
    from spherekit import __version__

    code, out, _ = run_cli(capsys, "--version")
    assert code == 0 and __version__ in out


def test_python_dash_m_spherekit():
    res = subprocess.run([sys.executable, "-m", "spherekit", "--help"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "usage: spherekit" in res.stdout and "demo" in res.stdout


def test_startup_imports_no_heavy_modules():
    code = ("import sys, spherekit.cli as c; c.build_parser(); "
            "print(sorted(m for m in ('torch', 'matplotlib', 'PIL', 'kornia', 'tqdm') if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


def test_unexpected_errors_exit_1_and_point_to_debug(monkeypatch, capsys, tmp_path):
    def boom(args):
        raise RuntimeError("kaboom")

    monkeypatch.setattr(cli.viz, "run", boom)
    code = main(["viz", str(tmp_path / "f.flo"), str(tmp_path / "o.png")])
    err = capsys.readouterr().err
    assert code == 1 and "kaboom" in err and "--debug" in err and "Traceback" not in err


def test_a_planted_internal_value_error_exits_1_with_the_debug_hint(monkeypatch, capsys, tmp_path):
    """Only spherekit's user errors (SpherekitError) exit 2: a plain ValueError is a bug, exit 1 and the hint;
    `spherekit --debug` (before the command) or the command's --debug show the traceback."""
    def bug(args):
        raise ValueError("an internal invariant broke")

    monkeypatch.setattr(cli.viz, "run", bug)
    argv = ["viz", str(tmp_path / "f.flo"), str(tmp_path / "o.png")]
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 1 and "ValueError: an internal invariant broke" in err and "rerun with --debug" in err
    assert len(err.strip().splitlines()) == 1
    for debug_argv in (["--debug", *argv], [*argv, "--debug"]):
        with pytest.raises(ValueError, match="an internal invariant broke"):
            main(debug_argv)


def test_a_user_error_exits_2_in_one_line(monkeypatch, capsys, tmp_path):
    from spherekit.errors import InputError, InputTypeError

    for exc in (InputError("flow must have shape (2, H, W)"), InputTypeError("flow must be an array"),
                cli.CLIError("--size must be positive")):
        def user_error(args, exc=exc):
            raise exc

        monkeypatch.setattr(cli.viz, "run", user_error)
        code, _, err = run_cli(capsys, "viz", tmp_path / "f.flo", tmp_path / "o.png")
        assert_user_error(code, err, str(exc))
        assert "--debug" not in err
    assert issubclass(cli.CLIError, InputError)


# ---------------------------------------------------------------- the commands imported when they run


@pytest.fixture
def fake_command(monkeypatch):
    """A command module (``build_parser``, ``run``) registered in ``MODEL_COMMANDS`` as ``fake``."""
    seen = []
    mod = types.ModuleType("spherekit_fake_cmd")

    def build_parser(parser):
        parser.add_argument("root")
        parser.add_argument("--epochs", type=int, default=1)
        parser.add_argument("--overwrite", action="store_true")
        return parser

    def run(args):
        seen.append(args)
        if args.root == "bad":
            raise FileExistsError("bad already holds files")
        return 3 if args.epochs == 3 else 0

    mod.build_parser, mod.run = build_parser, run
    monkeypatch.setitem(sys.modules, "spherekit_fake_cmd", mod)
    monkeypatch.setitem(cli.MODEL_COMMANDS, "fake", ("spherekit_fake_cmd", "a fake command"))
    return seen


def test_deferred_command_is_listed_and_gets_spherekit_conventions(fake_command, capsys):
    """One-line usage errors, --force mapped to the module's --overwrite, --debug, the run's exit code."""
    code, out, _ = run_cli(capsys, "--help")
    assert code == 0 and "fake" in out and "a fake command" in out
    assert run_cli(capsys, "fake", "out", "--epochs", "2")[0] == 0
    assert fake_command[-1].root == "out" and fake_command[-1].epochs == 2 and fake_command[-1].overwrite is False
    assert run_cli(capsys, "fake", "out", "--force")[0] == 0 and fake_command[-1].overwrite is True
    assert run_cli(capsys, "fake", "out", "--epochs", "3")[0] == 3
    code, _, err = run_cli(capsys, "fake")
    assert_user_error(code, err, "required: root")
    code, _, err = run_cli(capsys, "fake", "bad")
    assert_user_error(code, err, "bad already holds files")
    with pytest.raises(FileExistsError):
        main(["fake", "bad", "--debug"])


@pytest.mark.parametrize("name", sorted(cli.MODEL_COMMANDS))
def test_every_deferred_command_is_a_module_of_the_command_line(name):
    """Each entry names a module of spherekit.cli with build_parser, run and main (python -m runs it)."""
    import importlib

    module_name = cli.MODEL_COMMANDS[name][0]
    assert module_name.startswith("spherekit.cli.")
    module = importlib.import_module(module_name)
    assert all(callable(getattr(module, f)) for f in ("build_parser", "run", "main"))


def test_the_top_level_parser_does_not_import_the_deferred_commands():
    code = ("import sys, spherekit.cli as c; c.build_parser(); "
            "print(sorted(m for m, _ in c.MODEL_COMMANDS.values() if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


def test_make_dataset_command(tmp_path, capsys):
    code, out, _ = run_cli(capsys, "make-dataset", "--help")
    assert code == 0 and "example:" in out and "spherekit make-dataset" in out
    args = ["make-dataset", tmp_path / "d", "--sequences", 1, "--frames", 2, "--height", 8, "--no-progress"]
    code, out, err = run_cli(capsys, *args)
    assert code == 0, err
    flows = list((tmp_path / "d").rglob("*.flo"))
    assert len(flows) == 1
    code, _, err = run_cli(capsys, *args)
    assert_user_error(code, err, "already exists", "--force")
    assert run_cli(capsys, *args, "--force")[0] == 0
    assert run_cli(capsys, *args, "--overwrite")[0] == 0  # the module's own name for --force


@pytest.mark.parametrize("extra, fragments", [
    (["--height", "0"], ("argument --height: must be an integer >= 8, got 0",)),
    (["--height", "100000"], ("--height 100000: rendering 100000 x 200000 frames needs about", "of memory")),
    (["--quality", "500"], ("argument --quality: must be an integer in [1, 100], got 500",)),
    (["--max-rotation", "nan"], ("argument --max-rotation: must be a finite number",)),
    (["--seed", "-1"], ("argument --seed: must be an integer >= 0, got -1",)),
])
def test_make_dataset_bad_options(tmp_path, capsys, extra, fragments):
    code, _, err = run_cli(capsys, "make-dataset", tmp_path / "d", "--sequences", 1, "--frames", 2, *extra)
    assert_user_error(code, err, *fragments)
    assert list(tmp_path.iterdir()) == []


def test_flow_command_help():
    pytest.importorskip("torch")
    res = subprocess.run([sys.executable, "-m", "spherekit", "flow", "--help"], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert "spherekit flow" in res.stdout and "--checkpoint" in res.stdout


def test_model_names_are_the_registered_models():
    pytest.importorskip("torch")
    from spherekit.flow import list_models

    assert list(cli.MODEL_NAMES) == list_models()


def test_the_flow_options_static_names_are_the_librarys():
    """`spherekit flow --help` names geometries, views, fits and lookup modes without importing torch:
    each static tuple must be the library's."""
    pytest.importorskip("torch")
    from spherekit.cli import _flow_options as opts
    from spherekit.flow import GEOMETRIES, VIEWS
    from spherekit.flow.blocks.ondemand import CORR_BUDGET, CORR_MODES
    from spherekit.flow.inference import FITS

    assert opts.GEOMETRY_NAMES == tuple(GEOMETRIES)
    assert opts.VIEW_NAMES == tuple(VIEWS)
    assert opts.FIT_NAMES == tuple(FITS)
    assert opts.CORR_MODE_NAMES == tuple(CORR_MODES)
    assert opts.CORR_BUDGET_MIB * 2**20 == CORR_BUDGET


def test_flow_help_does_not_import_torch():
    """`python -m spherekit flow --help` prints its options without importing torch (seconds); the options
    are declared by `spherekit.cli._flow_options`."""
    pytest.importorskip("torch")
    code = ("import runpy, sys\nsys.argv = ['spherekit', 'flow', '--help']\n"
            "try:\n    runpy.run_module('spherekit', run_name='__main__')\nexcept SystemExit as exc:\n"
            "    code = exc.code\nprint('torch imported:', 'torch' in sys.modules, file=sys.stderr)\n"
            "raise SystemExit(code)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "--model" in res.stdout and "tanimg-dis" in res.stdout
    assert "torch imported: False" in res.stderr


def test_top_level_help_does_not_import_torch():
    """`spherekit --help` names the models from `MODEL_NAMES`: importing torch would take seconds."""
    pytest.importorskip("torch")
    code = ("import sys\nfrom spherekit.cli import main\ncode = main(['--help'])\n"
            "print('torch imported:', 'torch' in sys.modules, file=sys.stderr)\nraise SystemExit(code)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "prior-raft" in res.stdout
    assert "torch imported: False" in res.stderr
