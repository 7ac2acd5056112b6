"""`spherekit flow IMAGE1 IMAGE2 OUT`: the flow between two ERP panoramas, with a registered flow model.

The command line of [`estimate_flow`][spherekit.flow.inference.estimate_flow]; every option is
checked (one line naming it, exit code 2) before the model is built. This module declares the
options without importing torch (`spherekit flow --help` is immediate); the work is in
`spherekit.cli._flow_run`, imported when the command runs.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..io.dispatch import FLOW_EXTENSIONS
from ._common import int_option, run_command
from ._flow_options import DEFAULT_MODEL, FIT_NAMES, WEIGHT_FREE_MODEL, add_device_argument, add_model_arguments

__all__ = ["build_parser", "main", "run"]


def build_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of `spherekit flow` to `parser` (a `spherekit.cli` parser; see `run_command`)."""
    parser.description = ("Estimate optical flow between two ERP panoramas with a registered flow model "
                          "(see --model).")
    parser.epilog = ("examples:\n  spherekit flow frame1.png frame2.png flow.flo                  # tanimg-dis, no weights\n"
                     "  spherekit flow frame1.png frame2.png flow.flo --checkpoint prior_raft_city.pth\n"
                     "  spherekit flow frame1.png frame2.png flow.flo --model gma --geometry official "
                     "--checkpoint gma-things.pth --png flow.png")
    parser.add_argument("image1", metavar="IMAGE1", help="first frame (ERP image: .png, .jpg, ...)")
    parser.add_argument("image2", metavar="IMAGE2", help="second frame, same size")
    parser.add_argument("output", metavar="OUT", help=f"flow file ({', '.join(FLOW_EXTENSIONS)})")
    parser.add_argument("--checkpoint", help="official or spherekit checkpoint (.pth) of a learned --model (default "
                                             "then: prior-raft); a learned model without one has random weights (a "
                                             "warning says so) - useful only to test a set-up")
    parser.add_argument("--fit", choices=FIT_NAMES, default=None,
                        help="bring the images to a valid size by resizing (default, spherical geometry) or by "
                             "padding to multiples of 8 (default for --geometry official)")
    add_model_arguments(parser, default=None,
                        default_help=f"{WEIGHT_FREE_MODEL} without --checkpoint, {DEFAULT_MODEL} with one")
    parser.add_argument("--iters", type=int_option(1), default=12, help="refinement iterations (default: 12)")
    add_device_argument(parser)
    parser.add_argument("--orthogonal", metavar="OUT_B",
                        help="also write the second-branch flow of a dual-view model (view-B pixels)")
    parser.add_argument("--png", metavar="OUT_PNG",
                        help="also write the colour coding of the flow with its colour wheel and saturation radius "
                             "(as spherekit viz --legend)")
    return parser


def run(args: argparse.Namespace) -> int:
    """Run `spherekit flow` from parsed options: every option is checked before the model is built.

    Without `--model`: `tanimg-dis` (weight-free) without `--checkpoint`, `prior-raft` with one.
    """
    from ._flow_run import run_flow  # torch and the models: imported only when the command runs

    return run_flow(args)


def main(argv: Sequence[str] | None = None) -> int:
    """`spherekit flow IMAGE1 IMAGE2 OUT --checkpoint CKPT`: write the estimated flow (any spherekit flow format).

    The same as `spherekit flow ...`: user errors are one line on stderr and exit code 2.

    Returns:
        The exit code.
    """
    return run_command("spherekit flow", build_parser, run, list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    raise SystemExit(main())
