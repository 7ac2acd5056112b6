"""The `spherekit` command line (also `python -m spherekit`).

Commands:
    * `spherekit demo` — the main job on built-in data (no arguments needed);
    * `spherekit rotate IN OUT --ortho|--prim|--euler …|--axis-angle …` — images, flows, folders;
    * `spherekit convert-flow IN OUT --to ortho|prim` — flows between rotated views;
    * `spherekit eval PRED GT --protocol NAME` — metrics by region, of two flow files or two folders;
    * `spherekit viz FLOW OUT.png [--gt GT]` — flow colour coding and error maps;
    * `spherekit flow`, `train`, `evaluate` — the flow models (`spherekit.cli.flow`, `train`, `evaluate`;
      need torch); `spherekit make-dataset` — a synthetic dataset (`spherekit.cli.make_dataset`).

Every command has `--help` with an example, reports user errors as one line
on stderr with exit code 2 (`--debug` for the traceback), checks its outputs
against each other, its inputs and existing files before any work
(`check_outputs`), and overwrites nothing without `--force`. Only the command
that runs imports heavy modules (matplotlib, pillow, torch): the model and
dataset commands (`MODEL_COMMANDS`) are imported when they run.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from . import convert_flow, demo, rotate, viz
from . import eval as eval_cmd
from ._common import (
    EXIT_USAGE,
    EXTRAS,
    ArgumentParser,
    CLIError,
    HelpFormatter,
    check_memory,
    check_output_folder,
    check_outputs,
    create_parents,
    csv_number,
    float_option,
    install_hint,
    int_option,
    progress_bar,
    require_file,
    run_command,
    run_handler,
)
from ._flow_options import MODEL_NAMES

__all__ = [
    "main", "build_parser", "MODEL_COMMANDS", "MODEL_NAMES",
    "CLIError", "EXTRAS", "install_hint", "check_memory", "check_output_folder", "check_outputs", "create_parents",
    "csv_number", "float_option", "int_option", "progress_bar", "require_file", "run_command",
]

_BUILTIN = (demo, rotate, convert_flow, eval_cmd, viz)

MODEL_COMMANDS: dict[str, tuple[str, str]] = {
    "flow": ("spherekit.cli.flow", "estimate optical flow with a flow model ({models}; needs torch)"),
    "train": ("spherekit.cli.train", "train a flow model ({models}; needs torch)"),
    "evaluate": ("spherekit.cli.evaluate", "evaluate a flow model's checkpoint on a dataset ({models}; needs torch)"),
    "make-dataset": ("spherekit.cli.make_dataset", "write a synthetic panoramic flow dataset (FlowScape layout)"),
}
"""The commands whose modules (in this package) are imported only when they run: name -> (module, help).

Each module has `build_parser(parser)` and `run(args) -> int` (run through `run_command`: one-line
usage errors, `--force`, `--debug`) and `main(argv)`, so that `python -m spherekit.cli.train` (and
`torchrun -m spherekit.cli.train`) runs it too. `{models}` in a help text is replaced by the
registered flow models (`MODEL_NAMES`).
"""

_EPILOG = """examples:
  spherekit demo                                   # the main job on built-in data
  spherekit rotate pano.png ortho.png --ortho      # the PriOr orthogonal view of an image
  spherekit convert-flow flow.flo ortho.flo --to ortho
  spherekit eval predictions/ ground_truth/ --protocol prior --csv per_image.csv
  spherekit viz flow.flo flow.png --gt gt.flo

run 'spherekit COMMAND --help' for the options of a command."""




def _command_help(name: str, models: list[str] | None) -> str:
    text = MODEL_COMMANDS[name][1]
    if "{models}" not in text:
        return text
    listed = ", ".join(models) if models else f"see 'spherekit {name} --help'"
    return text.replace("{models}", f"--model {listed}" if models else listed)


def build_parser(*, with_models: bool = False) -> ArgumentParser:
    """The `spherekit` argument parser with every available command.

    Args:
        with_models: name the registered flow models (`MODEL_NAMES`) in the help of the model
            commands, as `spherekit --help` does.

    Returns:
        The parser; its `parse_args` gives the `command` and the `handler` that runs it.
    """
    from spherekit import __version__

    parser = ArgumentParser(prog="spherekit", formatter_class=HelpFormatter, epilog=_EPILOG,
                            description="Spherical geometry for panoramic (ERP) images and optical flow.")
    parser.add_argument("--version", action="version", version=f"spherekit {__version__}")
    parser.add_argument("--debug", dest="debug_all", action="store_true",
                        help="show the full traceback on errors (any command; the same as the command's --debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=ArgumentParser)
    for module in _BUILTIN:
        module.add_parser(sub)
    models = list(MODEL_NAMES) if with_models else None
    for name in MODEL_COMMANDS:
        sub.add_parser(name, help=_command_help(name, models), add_help=False)
    return parser


def _run_model_command(name: str, argv: list[str]) -> int:
    """Run the model or dataset command `name` on `argv`; its module is imported only now."""
    prog = f"spherekit {name}"

    def handler(_: argparse.Namespace) -> int | None:
        module = importlib.import_module(MODEL_COMMANDS[name][0])  # a missing dependency: one line, exit 2
        return run_command(prog, module.build_parser, module.run, argv)

    return run_handler(handler, argparse.Namespace(debug="--debug" in argv, prog=prog))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `spherekit` command line.

    Args:
        argv: the arguments after the program name (default `sys.argv[1:]`).

    Returns:
        The exit code: 0 on success, 2 for user errors (spherekit's `SpherekitError`: missing
        files, wrong formats, bad options, refused overwrites), 1 for unexpected failures (one
        line asking to rerun with `--debug`, which prints the traceback).

    Examples:
        >>> main(["rotate", "/nonexistent/pano.png", "/nonexistent/out.png", "--ortho"])
        2
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = False
    while argv and argv[0] == "--debug":  # `spherekit --debug COMMAND ...`
        debug, argv = True, argv[1:]
    if argv and argv[0] in MODEL_COMMANDS:
        return _run_model_command(argv[0], argv[1:] + (["--debug"] if debug else []))
    parser = build_parser(with_models=not argv or argv[0] in ("-h", "--help"))
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) and usage errors (2)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    args.prog = f"spherekit {args.command}"
    args.debug = debug or bool(getattr(args, "debug", False))
    return run_handler(args.handler, args)
