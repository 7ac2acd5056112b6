"""Shared pieces of the `spherekit` commands: errors, `--force`/`--debug`, outputs, options, progress.

Every command reports a user error (missing file, wrong format, bad option)
as one line `spherekit <command>: error: <message>` on stderr and exits with
code 2; `--debug` shows the traceback instead. Every command checks its
output paths with `check_outputs` before any work: no two outputs and no
output and input name the same file, and nothing is overwritten without
`--force`. Heavy modules (matplotlib, pillow, torch) are imported only by
the functions that need them, so `spherekit --help` starts fast.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar, get_args

import numpy as np

from spherekit._files import atomic_write, exclusive_outputs
from spherekit.errors import InputError, SpherekitError
from spherekit.io.image import IMAGE_EXTENSIONS, png_header
from spherekit.typing import Mode

__all__ = [
    "CLIError",
    "EXIT_OK",
    "EXIT_ERROR",
    "EXIT_USAGE",
    "MODES",
    "IMAGE_EXTENSIONS",
    "ArgumentParser",
    "HelpFormatter",
    "EXTRAS",
    "common_parent",
    "run_handler",
    "run_command",
    "install_hint",
    "require_file",
    "require_dir",
    "check_outputs",
    "check_output_folder",
    "write_per_image_csv",
    "create_parents",
    "reject_nested_folders",
    "folder_inputs",
    "int_option",
    "float_option",
    "physical_memory",
    "format_bytes",
    "check_memory",
    "file_kind",
    "iter_files",
    "progress",
    "progress_bar",
    "read_image",
    "png_header",
    "is_kitti_flow",
    "write_image",
    "add_rotation_arguments",
    "add_rotation_modifiers",
    "rotation_from_args",
    "describe_rotation",
    "csv_number",
    "CSV_DIGITS",
]

EXIT_OK = 0
#: Unexpected failure (a bug or an environment problem); the message says to rerun with `--debug`.
EXIT_ERROR = 1
#: User error: missing file, wrong format, bad option (argparse uses 2 too).
EXIT_USAGE = 2

MODES: tuple[Mode, ...] = get_args(Mode)
"""the `--mode` choices of the resampling commands (`spherekit.typing.Mode`)"""

T = TypeVar("T")


class CLIError(InputError):
    """A user error of the command line (an `InputError`): reported as one line on stderr, exit code 2 (`EXIT_USAGE`)."""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the line breaks of descriptions and example epilogs."""


class ArgumentParser(argparse.ArgumentParser):
    """`argparse.ArgumentParser` whose usage errors are one line on stderr (exit code 2)."""

    def error(self, message: str) -> Any:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def common_parent(*, force: bool = True) -> argparse.ArgumentParser:
    """Parent parser with `--debug` (and `--force` for commands that write files)."""
    parent = argparse.ArgumentParser(add_help=False)
    if force:
        parent.add_argument("--force", action="store_true", help="overwrite existing output files")
    parent.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    return parent


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


#: The optional dependencies of spherekit by import name, and the extra that installs each
#: (`pip install "spherekit[EXTRA]"`, see `pyproject.toml`).
EXTRAS: dict[str, str] = {
    "torch": "torch",
    "kornia": "torch",
    "PIL": "io",
    "matplotlib": "io",
    "tqdm": "io",
    "torchmetrics": "metrics",
}


def install_hint(exc: ImportError) -> str:
    """The message for a missing dependency: what is missing and the `pip install` command that adds it.

    Returns:
        The message, one line.

    Examples:
        >>> print(install_hint(ModuleNotFoundError("No module named 'torch'", name="torch")))
        No module named 'torch': this command needs torch; install it with pip install "spherekit[torch]"
    """
    text = str(exc)
    if "pip install" in text:  # the message already says how
        return text
    root = (getattr(exc, "name", None) or "").split(".")[0]
    if root in EXTRAS:
        package = "pillow" if root == "PIL" else root
        return f'{text}: this command needs {package}; install it with pip install "spherekit[{EXTRAS[root]}]"'
    return f"{text} (a dependency is missing)"


def _error_message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.strerror}: {exc.filename}"
    if isinstance(exc, ImportError):
        return install_hint(exc)
    return str(exc) or type(exc).__name__


def run_handler(handler: Callable[[argparse.Namespace], int | None], args: argparse.Namespace) -> int:
    """Run a command handler and turn exceptions into one-line messages and exit codes.

    User errors exit with 2 and one line: spherekit's own
    ([`SpherekitError`][spherekit.errors.SpherekitError]: `CLIError`, the `InputError` /
    `InputTypeError` of every argument check, [`spherekit.io.FlowFileError`][spherekit.io._common.FlowFileError]),
    missing files and other `OSError`, and missing optional dependencies. Anything else, a plain
    `ValueError` or `TypeError` included, is not a statement about the input: it exits with 1 and
    asks to rerun with `--debug`. With `args.debug` the exception propagates (full traceback).

    Returns:
        The exit code (the handler's return value, 0 when it returns None).
    """
    prog = getattr(args, "prog", "spherekit")
    try:
        with exclusive_outputs(not getattr(args, "force", False)):  # no --force: outputs created exclusively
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
    except (SpherekitError, OSError, ImportError) as exc:
        if getattr(args, "debug", False):
            raise
        print(f"{prog}: error: {_one_line(_error_message(exc))}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:
        if getattr(args, "debug", False):
            raise
        print(f"{prog}: error: {type(exc).__name__}: {_one_line(str(exc))} (rerun with --debug for the traceback)",
              file=sys.stderr)
        return EXIT_ERROR


def run_command(
    prog: str,
    build_parser: Callable[[argparse.ArgumentParser], Any],
    run: Callable[[argparse.Namespace], int | None],
    argv: Sequence[str],
) -> int:
    """Run a command whose options `build_parser(parser)` adds and whose work `run(args)` does.

    The parser is a spherekit `ArgumentParser` (usage errors are one line, exit code 2) with
    `--force` (unless `build_parser` added it; a module's `--overwrite` then follows it) and
    `--debug`; `run` goes through `run_handler`. This is how `spherekit flow / train /
    evaluate / make-dataset` run, and what their modules' `main(argv)` do.

    Returns:
        The exit code (0 for `--help`).
    """
    argv = list(argv)
    debug = "--debug" in argv

    def handler(_: argparse.Namespace) -> int | None:
        parser = ArgumentParser(prog=prog, formatter_class=HelpFormatter)
        build_parser(parser)
        if "--force" not in parser._option_string_actions:
            parser.add_argument("--force", action="store_true", help="overwrite existing output files")
        if "--debug" not in parser._option_string_actions:
            parser.add_argument("--debug", action="store_true", help="show the full traceback on errors")
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help (0) and usage errors (2, already reported in one line)
            return exc.code if isinstance(exc.code, int) else EXIT_USAGE
        if hasattr(args, "overwrite") and getattr(args, "force", False):
            args.overwrite = True
        args.prog = prog
        with exclusive_outputs(not args.force):
            return run(args)

    return run_handler(handler, argparse.Namespace(debug=debug, prog=prog))


def require_file(path: str | os.PathLike[str], what: str = "input file") -> Path:
    """`path` as a Path, or `CLIError` when it is not an existing file.

    Returns:
        The file as a `Path`.
    """
    p = Path(path)
    if not p.exists():
        raise CLIError(f"{what} not found: {p}")
    if not p.is_file():
        raise CLIError(f"{what} is not a file: {p}")
    return p


def require_dir(path: str | os.PathLike[str], what: str = "input folder") -> Path:
    """`path` as a Path, or `CLIError` when it is not an existing folder."""
    p = Path(path)
    if not p.exists():
        raise CLIError(f"{what} not found: {p}")
    if not p.is_dir():
        raise CLIError(f"{what} is not a folder: {p}")
    return p


PathArg = str | os.PathLike[str]
#: A command's named paths: a mapping label -> path, or `(label, path)` pairs (labels repeat for folders;
#: None paths, options not given, are skipped).
NamedPaths = Mapping[str, PathArg | None] | Iterable[tuple[str, PathArg | None]]


def _named(paths: NamedPaths | None) -> list[tuple[str, Path]]:
    if paths is None:
        return []
    items = paths.items() if isinstance(paths, Mapping) else paths
    return [(str(label), Path(p)) for label, p in items if p is not None]


def _identity(path: Path) -> tuple[Any, ...]:
    """What makes two paths the same file: device and inode when it exists (links), else the resolved path."""
    try:
        st = path.stat()
    except OSError:
        return ("path", os.path.normcase(os.path.realpath(path)))
    return ("inode", st.st_dev, st.st_ino)


def _blocking_ancestor(path: Path) -> Path | None:
    """The nearest existing ancestor of `path` when it is not a folder (nothing can be created below it)."""
    for parent in path.parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def check_output_folder(label: str, path: PathArg) -> Path:
    """An output folder as a Path, or `CLIError` when it (or a parent) exists and is not a folder.

    Returns:
        The folder as a `Path` (it may not exist yet).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise CLIError(f"{label} must be a folder; {p} is a file")
    blocked = _blocking_ancestor(p)
    if blocked is not None:
        raise CLIError(f"{label} {p} cannot be created: {blocked} is a file")
    return p


def check_outputs(outputs: NamedPaths, *, inputs: NamedPaths | None = None, force: bool = False,
                  may_exist: NamedPaths | None = None) -> list[Path]:
    """Check a command's output files before any work starts; returns them (without `may_exist`) as Paths.

    Args:
        outputs: the files the command writes, by the option or argument that names them
            (`{"OUT": ..., "--csv": ...}` or `(label, path)` pairs; None values are skipped).
        inputs: the files it reads, labelled the same way.
        force: whether existing files may be replaced (`--force`).
        may_exist: outputs meant to exist already (a log appended to, the state of a resumed
            run): checked against the other outputs and the inputs, but not against `force`.

    Returns:
        The output files of `outputs` as `Path`s, in the order given (not those of `may_exist`).

    Raises:
        CLIError: two outputs are the same file; an output is one of the inputs (even with
            `--force`: the input would be destroyed while it is read); an output is an existing
            folder or lies below a file; an output exists and `force` is false.
    """
    outs, ins, kept = _named(outputs), _named(inputs), _named(may_exist)
    seen: dict[tuple[Any, ...], tuple[str, Path]] = {}
    for label, p in outs + kept:
        key = _identity(p)
        if key in seen:
            other, q = seen[key]
            names = f"{other} and {label}" if other != label else f"two {label} files"
            raise CLIError(f"{names} are the same file: {q}" + ("" if q == p else f" and {p}"))
        seen[key] = (label, p)
    for label, p in ins:
        hit = seen.get(_identity(p))
        if hit is not None:
            raise CLIError(f"{hit[0]} would overwrite the input {label}: {hit[1]}")
    existing = []
    for label, p in outs + kept:
        if p.is_dir():
            raise CLIError(f"{label} {p} is a folder; cannot overwrite it with a file")
        blocked = _blocking_ancestor(p)
        if blocked is not None:
            raise CLIError(f"{label} {p} cannot be written: {blocked} is a file, not a folder")
        if p.exists() and (label, p) not in kept:
            existing.append((label, p))
    if existing and not force:
        label, p = existing[0]
        more = f" (and {len(existing) - 1} more)" if len(existing) > 1 else ""
        raise CLIError(f"{label} {p}{more} already exists; pass --force to overwrite")
    return [p for _, p in outs]


def reject_nested_folders(src: PathArg, dst: PathArg) -> None:
    """`CLIError` when the output folder `dst` is the input folder `src` or lies inside it.

    Its outputs would be read back as inputs by the next run over `src`.
    """
    s, d = Path(os.path.realpath(src)), Path(os.path.realpath(dst))
    if d == s:
        raise CLIError(f"OUT and IN are the same folder: {dst}; write the outputs to another folder")
    if s in d.parents:
        raise CLIError(f"OUT {dst} is inside IN {src}: its files would be read as inputs next time; "
                       "write the outputs to another folder")


def folder_inputs(src: Path, dst: Path, extensions: Sequence[str], *, force: bool, what: str,
                  keep: Callable[[Path], bool] | None = None) -> tuple[list[Path], list[Path]]:
    """The files a folder command (IN and OUT folders) processes, checked before any work: `(files, skipped)`.

    `dst` must not be a file nor `src` or inside it (`reject_nested_folders`); `files` are the
    files under `src` with one of `extensions` for which `keep(src / rel)` holds (all without
    `keep`), relative to `src`, the others are `skipped`; their outputs `dst / rel` go through
    `check_outputs` against the inputs and `force`.

    Raises:
        CLIError: any of the above fails, or no file is kept (`"no <what> in <src>"`).
    """
    if dst.exists() and not dst.is_dir():
        raise CLIError(f"IN is a folder, so OUT must be a folder too; {dst} is a file")
    reject_nested_folders(src, dst)
    files, skipped = iter_files(src, extensions)
    if keep is not None:
        dropped = [f for f in files if not keep(src / f)]
        files = [f for f in files if f not in dropped]
        skipped += dropped
    if not files:
        raise CLIError(f"no {what} in {src}")
    check_outputs([("OUT", dst / f) for f in files], inputs=[("IN", src / f) for f in files], force=force)
    return files, skipped


def create_parents(paths: Iterable[PathArg]) -> None:
    """Create the parent folders of output files (after `check_outputs`)."""
    for p in paths:
        Path(p).parent.mkdir(parents=True, exist_ok=True)


#: significant digits of the numbers in the commands' CSV files (`csv_number`)
CSV_DIGITS = 6


def write_per_image_csv(path: str | os.PathLike[str], names: Sequence[str], metrics: Sequence[Any]) -> None:
    """One row per image and region: `image, region, pixels, epe_px, sepe_<unit>, px1, ...` (`spherekit eval --csv`,
    `spherekit evaluate --csv`).

    Args:
        path: the CSV file, written atomically (the caller has checked it may be written).
        names: the image names, one per entry of `metrics`.
        metrics: one [`FlowMetrics`][spherekit.metrics.accumulator.FlowMetrics] per image (e.g.
            [`FlowMetricAccumulator.per_image`][spherekit.metrics.accumulator.FlowMetricAccumulator.per_image]),
            all of one protocol; numbers as `csv_number`.

    Raises:
        InputError: `names` and `metrics` differ in length, or there is no image.
    """
    if len(names) != len(metrics):
        raise InputError(f"names and metrics must have one entry per image, got {len(names)} and {len(metrics)}")
    if not metrics:
        raise InputError("no per-image metrics to write")
    protocol = metrics[0].protocol
    units = {"epe": "px", "sepe": protocol.unit}
    columns = list(next(iter(metrics[0].values.values())))
    with atomic_write(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["image", "region", "pixels", *(f"{c}_{units[c]}" if c in units else c for c in columns)])
        for name, m in zip(names, metrics, strict=True):
            for region, values in m.values.items():
                w.writerow([name, region, m.counts[region]["pixels"], *(csv_number(values[c]) for c in columns)])


def csv_number(value: float) -> str:
    """A metric as written to a CSV file: `CSV_DIGITS` significant digits (`%.6g`), `nan`/`inf` as such.

    The metrics are means of float32 flows, good to about 7 digits; more would print summation
    noise (`0.9999999999999993`).

    Returns:
        The number's text for a CSV cell.

    Examples:
        >>> csv_number(0.9999999999999993), csv_number(12.3456789), csv_number(float("nan"))
        ('1', '12.3457', 'nan')
    """
    return f"{float(value):.{CSV_DIGITS}g}"


# --------------------------------------------------------------------------- option values


def int_option(minimum: int | None = None, maximum: int | None = None) -> Callable[[str], int]:
    """An argparse `type` for integers in `[minimum, maximum]`: a bad value is a one-line usage error naming the option.

    Returns:
        The `type` callable: it parses a string into an `int` in range, or raises `argparse.ArgumentTypeError`.

    Examples:
        >>> int_option(1)("3")
        3
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"must be an integer {_bounds(minimum, maximum)}, got {text}")
        return value

    parse.__name__ = "integer"
    return parse


def float_option(minimum: float | None = None, maximum: float | None = None, *,
                 exclusive: bool = False) -> Callable[[str], float]:
    """An argparse `type` for finite numbers in `[minimum, maximum]` (`(minimum, maximum]` with `exclusive`).

    Returns:
        The `type` callable: it parses a string into a `float` in range, or raises `argparse.ArgumentTypeError`.
    """

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        low = minimum is not None and (value <= minimum if exclusive else value < minimum)
        if not np.isfinite(value) or low or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"must be a finite number {_bounds(minimum, maximum, exclusive)}, "
                                             f"got {text}")
        return value

    parse.__name__ = "number"
    return parse


def _bounds(minimum: float | None, maximum: float | None, exclusive: bool = False) -> str:
    if minimum is not None and maximum is not None:
        return f"in {'(' if exclusive else '['}{minimum:g}, {maximum:g}]"
    if minimum is not None:
        return f"{'>' if exclusive else '>='} {minimum:g}"
    return f"<= {maximum:g}" if maximum is not None else ""


def physical_memory() -> int | None:
    """This machine's physical memory in bytes (None where the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def format_bytes(n: float) -> str:
    """`n` bytes in binary units (`"1.5 GiB"`).

    Examples:
        >>> format_bytes(3 * 2**30)
        '3 GiB'
    """
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
        if abs(n) < 1024 or unit == "EiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


def check_memory(option: str, what: str, needed: float, available: int | None = None,
                 where: str = "this machine") -> None:
    """`CLIError` naming `option` when `what` needs more memory (`needed` bytes) than `available`.

    Args:
        option: the option (and value) that sets the size, e.g. `"--size 100000"`.
        what: the work, e.g. `"a 100000 x 200000 panorama"`.
        needed: the estimated bytes.
        available: the memory there is (default: `physical_memory()`; no check when unknown).
        where: the memory's name in the message.
    """
    available = physical_memory() if available is None else available
    if available is not None and needed > available:
        raise CLIError(f"{option}: {what} needs about {format_bytes(needed)} of memory, more than the "
                       f"{format_bytes(available)} of {where}; use a smaller size")


def file_kind(path: str | os.PathLike[str], *, png: str = "image") -> str:
    """`"image"` or `"flow"` from the extension, `CLIError` otherwise.

    Args:
        path: a file name.
        png: what `.png` means: `"image"` (8-bit picture) or `"flow"` (KITTI 16-bit flow).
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


def is_kitti_flow(path: str | os.PathLike[str]) -> bool:
    """Whether a PNG file is a KITTI flow: 16-bit RGB whose blue channel is the 0/1 validity flag.

    A 16-bit RGB photograph has other blue values, so it stays an image.
    """
    if png_header(path) != (16, 2):
        return False
    from spherekit.io import read_png

    blue = read_png(path)[2]
    return bool(np.all(blue <= 1))


def iter_files(root: Path, extensions: Sequence[str]) -> tuple[list[Path], list[Path]]:
    """Files under `root` (recursive, sorted) as paths relative to it: `(matching, skipped)`."""
    matching: list[Path] = []
    skipped: list[Path] = []
    for p in sorted(root.rglob("*")):
        if p.is_file():
            (matching if p.suffix.lower() in extensions else skipped).append(p.relative_to(root))
    return matching, skipped


class _NoBar:
    """What `progress_bar` returns off a terminal: the tqdm methods the commands use, doing nothing."""

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, *args: Any, **kwargs: Any) -> None:
        pass

    def close(self) -> None:
        pass

    @staticmethod
    def write(text: str) -> None:
        print(text)

    def __enter__(self) -> _NoBar:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def progress_bar(total: int | None = None, *, desc: str | None = None, unit: str = "it",
                 disable: bool = False) -> Any:
    """A tqdm progress bar on stderr when stderr is a terminal (and tqdm is installed), else a silent stand-in.

    Both have `update(n)`, `set_postfix(...)`, `write(text)` (to stdout), `close()` and work as
    context managers, so logs and pipes never receive bars. `disable` forces the stand-in.

    Returns:
        The progress bar, or the silent stand-in with the same methods.
    """
    isatty = getattr(sys.stderr, "isatty", None)
    if disable or not (callable(isatty) and isatty()):
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:
        return _NoBar()
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True)


def progress(items: Iterable[T], *, total: int | None = None, desc: str | None = None,
             unit: str = "file") -> Iterator[T]:
    """Iterate over `items`, with a `progress_bar` of `total` steps on a terminal."""
    with progress_bar(total, desc=desc, unit=unit) as bar:
        for item in items:
            yield item
            bar.update(1)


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
    """Add the rotation options to a mutually exclusive `group`.

    `--ortho`/`--prim` (when `views`), `--euler AXES A B C` and
    `--axis-angle X Y Z`; `--degrees` and `--frame` are added by
    `add_rotation_modifiers`.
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
    """`--degrees` and `--frame` for `--euler`/`--axis-angle`."""
    parser.add_argument("--degrees", action="store_true", help="angles of --euler/--axis-angle are in degrees")
    parser.add_argument("--frame", choices=("extrinsic", "intrinsic"),
                        help="for --euler: 'extrinsic' rotates about the fixed world axes (first letter first), "
                             "'intrinsic' about the moving camera axes (first letter first); required with "
                             "--euler, there is no default on purpose")


def rotation_from_args(args: argparse.Namespace) -> np.ndarray | None:
    """The `(3, 3)` rotation the options name (None when no rotation option was given)."""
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
