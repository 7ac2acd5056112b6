"""Shared pieces of the ``spherekit`` commands: errors, ``--force``/``--debug``, file kinds, rotations, progress.

Every command reports a user error (missing file, wrong format, bad option)
as one line ``spherekit <command>: error: <message>`` on stderr and exits with
code 2; ``--debug`` shows the traceback instead. Nothing is overwritten
without ``--force``. Heavy modules (matplotlib, pillow, torch) are imported
only by the functions that need them, so ``spherekit --help`` starts fast.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence, TypeVar

import numpy as np

from spherekit.io.image import IMAGE_EXTENSIONS, png_header

__all__ = [
    "CLIError",
    "EXIT_OK",
    "EXIT_ERROR",
    "EXIT_USAGE",
    "IMAGE_EXTENSIONS",
    "ArgumentParser",
    "HelpFormatter",
    "common_parent",
    "run_handler",
    "require_file",
    "require_dir",
    "check_writable",
    "prepare_output",
    "file_kind",
    "iter_files",
    "progress",
    "read_image",
    "png_header",
    "write_image",
    "add_rotation_arguments",
    "add_rotation_modifiers",
    "rotation_from_args",
    "describe_rotation",
]

EXIT_OK = 0
#: Unexpected failure (a bug or an environment problem); the message says to rerun with ``--debug``.
EXIT_ERROR = 1
#: User error: missing file, wrong format, bad option (argparse uses 2 too).
EXIT_USAGE = 2


T = TypeVar("T")


class CLIError(Exception):
    """A user error: reported as one line on stderr, exit code 2 (:data:`EXIT_USAGE`)."""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the line breaks of descriptions and example epilogs."""


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line on stderr (exit code 2)."""

    def error(self, message: str) -> Any:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def common_parent(*, force: bool = True) -> argparse.ArgumentParser:
    """Parent parser with ``--debug`` (and ``--force`` for commands that write files)."""
    parent = argparse.ArgumentParser(add_help=False)
    if force:
        parent.add_argument("--force", action="store_true", help="overwrite existing output files")
    parent.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    return parent


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _error_message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.strerror}: {exc.filename}"
    if isinstance(exc, ImportError):
        return f"{exc} (a dependency is missing)"
    return str(exc) or type(exc).__name__


def run_handler(handler: Callable[[argparse.Namespace], int | None], args: argparse.Namespace) -> int:
    """Run a command handler and turn exceptions into one-line messages and exit codes.

    User errors (:class:`CLIError`, missing files and other ``OSError``,
    ``ValueError``/``TypeError`` from spherekit's argument checks, including
    :class:`spherekit.io.FlowFileError`, and missing optional dependencies)
    exit with 2; anything else exits with 1 and asks for ``--debug``. With
    ``args.debug`` the exception propagates (full traceback).

    Returns:
        The exit code (the handler's return value, 0 when it returns None).
    """
    prog = getattr(args, "prog", "spherekit")
    try:
        code = handler(args)
        return EXIT_OK if code is None else int(code)
    except KeyboardInterrupt:
        if getattr(args, "debug", False):
            raise
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `spherekit demo | head -1`: stop quietly, like other Unix tools
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
        return EXIT_ERROR
    except (CLIError, OSError, ValueError, TypeError, ImportError) as exc:
        if getattr(args, "debug", False):
            raise
        print(f"{prog}: error: {_one_line(_error_message(exc))}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # noqa: BLE001 - reported, with a pointer to --debug
        if getattr(args, "debug", False):
            raise
        print(f"{prog}: error: {type(exc).__name__}: {_one_line(str(exc))} (rerun with --debug for the traceback)",
              file=sys.stderr)
        return EXIT_ERROR


def require_file(path: str | os.PathLike[str], what: str = "input file") -> Path:
    """``path`` as a Path, or :class:`CLIError` when it is not an existing file."""
    p = Path(path)
    if not p.exists():
        raise CLIError(f"{what} not found: {p}")
    if not p.is_file():
        raise CLIError(f"{what} is not a file: {p}")
    return p


def require_dir(path: str | os.PathLike[str], what: str = "input folder") -> Path:
    """``path`` as a Path, or :class:`CLIError` when it is not an existing folder."""
    p = Path(path)
    if not p.exists():
        raise CLIError(f"{what} not found: {p}")
    if not p.is_dir():
        raise CLIError(f"{what} is not a folder: {p}")
    return p


def check_writable(paths: Iterable[str | os.PathLike[str]], force: bool) -> None:
    """:class:`CLIError` if any of ``paths`` exists and ``force`` is false (checked before writing anything)."""
    existing = [Path(p) for p in paths if Path(p).exists()]
    if existing and not force:
        more = f" (and {len(existing) - 1} more)" if len(existing) > 1 else ""
        raise CLIError(f"{existing[0]}{more} already exists; pass --force to overwrite")
    for p in existing:
        if p.is_dir():
            raise CLIError(f"{p} is a folder; cannot overwrite it with a file")


def prepare_output(path: str | os.PathLike[str], force: bool) -> Path:
    """Check one output file against ``--force`` and create its parent folder."""
    p = Path(path)
    check_writable([p], force)
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def file_kind(path: str | os.PathLike[str], *, png: str = "image") -> str:
    """``"image"`` or ``"flow"`` from the extension, :class:`CLIError` otherwise.

    Args:
        path: a file name.
        png: what ``.png`` means: ``"image"`` (8-bit picture) or ``"flow"`` (KITTI 16-bit flow).
    """
    from spherekit.io import FLOW_EXTENSIONS

    ext = Path(path).suffix.lower()
    if ext == ".png":
        return png
    if ext in IMAGE_EXTENSIONS:
        return "image"
    if ext in FLOW_EXTENSIONS:
        return "flow"
    known = sorted(set(IMAGE_EXTENSIONS) | set(FLOW_EXTENSIONS))
    raise CLIError(f"unsupported file type {ext or '(no extension)'!r} for {path}; expected one of {', '.join(known)}")


def iter_files(root: Path, extensions: Sequence[str]) -> tuple[list[Path], list[Path]]:
    """Files under ``root`` (recursive, sorted) as paths relative to it: ``(matching, skipped)``."""
    matching, skipped = [], []
    for p in sorted(root.rglob("*")):
        if p.is_file():
            (matching if p.suffix.lower() in extensions else skipped).append(p.relative_to(root))
    return matching, skipped


def progress(items: Iterable[T], *, total: int | None = None, desc: str | None = None) -> Iterator[T]:
    """Iterate with a tqdm progress bar on stderr (when tqdm is installed and stderr is a terminal)."""
    try:
        from tqdm import tqdm
    except ImportError:
        yield from items
        return
    yield from tqdm(items, total=total, desc=desc, unit="file", disable=None, file=sys.stderr)


# --------------------------------------------------------------------------- images


def read_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a PNG/JPEG as a channel-first numpy image `(C, H, W)` with `spherekit.read_image`.

    8-bit images (grey, grey+alpha, RGB, RGBA; palette, 1-bit and CMYK images
    are expanded) are uint8; 16-bit PNGs stay uint16.

    Raises:
        CLIError: the file does not exist.
        spherekit.io.ImageFileError: not an image file spherekit reads (a `ValueError`).
    """
    from spherekit.io import read_image as read

    return read(require_file(path))


def write_image(path: str | os.PathLike[str], image: Any) -> None:
    """Write a channel-first image `(C, H, W)` as PNG/JPEG (from the extension) with `spherekit.write_image`.

    uint8 images give 8-bit files and uint16 images 16-bit PNGs (a JPEG holds 8 bits).
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in IMAGE_EXTENSIONS:
        raise CLIError(f"{p}: images are written as {', '.join(IMAGE_EXTENSIONS)}, not {ext or '(no extension)'!r}")
    from spherekit.io import write_image as write

    write(p, image)


# --------------------------------------------------------------------------- rotations


def add_rotation_arguments(group: Any, *, views: bool = True) -> None:
    """Add the rotation options to a mutually exclusive ``group``.

    ``--ortho``/``--prim`` (when ``views``), ``--euler AXES A B C`` and
    ``--axis-angle X Y Z``; ``--degrees`` and ``--frame`` are added by
    :func:`add_rotation_modifiers`.
    """
    if views:
        group.add_argument("--ortho", action="store_true",
                           help="the PriOr orthogonal view (R = R_x(-90 deg), spherekit.R_ORTHO)")
        group.add_argument("--prim", action="store_true",
                           help="back to the primitive view from an orthogonal one (R = R_ORTHO^T)")
    group.add_argument("--euler", nargs=4, metavar=("AXES", "A", "B", "C"),
                       help="Euler angles about three axes, e.g. 'zyx 30 10 0' (radians unless --degrees; "
                            "needs --frame)")
    group.add_argument("--axis-angle", nargs=3, type=float, metavar=("X", "Y", "Z"),
                       help="rotation vector: unit axis times angle (radians unless --degrees)")


def add_rotation_modifiers(parser: argparse.ArgumentParser) -> None:
    """``--degrees`` and ``--frame`` for ``--euler``/``--axis-angle``."""
    parser.add_argument("--degrees", action="store_true", help="angles of --euler/--axis-angle are in degrees")
    parser.add_argument("--frame", choices=("extrinsic", "intrinsic"),
                        help="for --euler: 'extrinsic' rotates about the fixed world axes (first letter first), "
                             "'intrinsic' about the moving camera axes (first letter first); required with "
                             "--euler, there is no default on purpose")


def rotation_from_args(args: argparse.Namespace) -> np.ndarray | None:
    """The ``(3, 3)`` rotation the options name (None when no rotation option was given)."""
    import spherekit as sk

    scale = np.pi / 180.0 if getattr(args, "degrees", False) else 1.0
    if getattr(args, "ortho", False):
        return np.asarray(sk.R_ORTHO, dtype=np.float64)
    if getattr(args, "prim", False):
        return np.ascontiguousarray(np.asarray(sk.R_ORTHO, dtype=np.float64).T)
    if getattr(args, "euler", None) is not None:
        axes, *values = args.euler
        axes = axes.lower()
        if len(axes) != 3 or any(a not in "xyz" for a in axes):
            raise CLIError(f"--euler AXES must be three letters from 'xyz' (e.g. zyx), got {args.euler[0]!r}")
        try:
            angles = np.array([float(v) for v in values]) * scale
        except ValueError:
            raise CLIError(f"--euler angles must be numbers, got {' '.join(values)!r}") from None
        if args.frame is None:
            raise CLIError("--euler needs --frame extrinsic|intrinsic (the order matters and there is no default)")
        return np.asarray(sk.euler_to_matrix(angles, axes, frame=args.frame), dtype=np.float64)
    if getattr(args, "axis_angle", None) is not None:
        vec = np.asarray(args.axis_angle, dtype=np.float64) * scale
        if not np.all(np.isfinite(vec)):
            raise CLIError(f"--axis-angle must be finite numbers, got {args.axis_angle}")
        return np.asarray(sk.axis_angle_to_matrix(vec), dtype=np.float64)
    return None


def describe_rotation(R: np.ndarray) -> str:
    """Short text for a report: the rotation angle and axis."""
    from spherekit.rotations import matrix_to_axis_angle

    v = np.asarray(matrix_to_axis_angle(np.asarray(R, dtype=np.float64)))
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return "identity rotation"
    axis = v / angle
    return f"rotation by {np.degrees(angle):.4g} deg about ({axis[0]:.3g}, {axis[1]:.3g}, {axis[2]:.3g})"
