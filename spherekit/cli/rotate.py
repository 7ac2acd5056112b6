"""`spherekit rotate`: rotated views of ERP images, flows and whole folders.

Images are resampled (`J(d) = I(R·d)`, seamless, uint8 kept and rounded);
flows are *converted* to the rotated view with
[`spherekit.flowfields.convert_flow`][spherekit.flowfields.convert.convert_flow]
(the endpoints are rotated, not the pixel values resampled).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from ..typing import Mode
from ._common import (
    IMAGE_EXTENSIONS,
    MODES,
    CLIError,
    HelpFormatter,
    add_rotation_arguments,
    add_rotation_modifiers,
    check_outputs,
    common_parent,
    create_parents,
    describe_rotation,
    file_kind,
    folder_inputs,
    is_kitti_flow,
    progress,
    read_image,
    rotation_from_args,
    write_image,
)

__all__ = ["add_parser", "run", "MODES"]


EPILOG = """examples:
  spherekit rotate pano.png ortho.png --ortho             # the PriOr orthogonal view
  spherekit rotate ortho.png pano.png --prim              # and back
  spherekit rotate pano.jpg turned.jpg --yaw 90 --pitch 20 --mode bicubic   # centred on lon 90, lat 20
  spherekit rotate pano.jpg turned.jpg --euler zyx 90 20 0 --degrees --frame intrinsic
  spherekit rotate flow.flo flow_ortho.flo --ortho        # flows are converted exactly, not resampled
  spherekit rotate frames/ frames_ortho/ --ortho          # every image and flow in a folder (recursive)

The view rotated by R is the panorama seen by a camera rotated by R: J(d) = I(R d).
--yaw/--pitch/--roll (degrees) are spherekit.yaw_pitch_roll_to_matrix: yaw > 0 turns towards increasing
longitude, pitch > 0 looks up, roll > 0 turns the camera clockwise as seen from behind it (the image
content turns counter-clockwise); the output's centre shows longitude YAW, latitude PITCH.
.png/.jpg/.jpeg are images; .flo/.pfm/.npy/.npz are flows, and so is a KITTI flow .png (16-bit RGB,
blue = valid flag): it is detected and converted as a flow, never resampled like an image."""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register `rotate` on the `spherekit` subparsers."""
    p = sub.add_parser("rotate", parents=[common_parent()], formatter_class=HelpFormatter, epilog=EPILOG,
                       help="rotated view of an image, a flow or a folder",
                       description="Write the view rotated by R of an ERP image or flow, or of every image "
                                   "and flow in a folder.")
    p.add_argument("input", metavar="IN",
                   help="image (.png/.jpg), flow (.flo/.pfm/.npy/.npz, KITTI .png) or folder")
    p.add_argument("output", metavar="OUT", help="output file (same kind as IN) or folder")
    group = p.add_mutually_exclusive_group()
    add_rotation_arguments(group)
    for name, text in (("yaw", "turn towards increasing longitude (to the right)"), ("pitch", "look up"),
                       ("roll", "turn the camera clockwise about its viewing axis, seen from behind it")):
        p.add_argument(f"--{name}", type=float, metavar="DEG",
                       help=f"camera {name} in degrees: {text} (combine --yaw, --pitch and --roll; "
                            "not with the other rotation options)")
    add_rotation_modifiers(p)
    p.add_argument("--mode", choices=MODES, default="bilinear",
                   help="interpolation of images (and of a flow's endpoint field) (default: bilinear)")
    p.set_defaults(handler=run)
    return p


class _Rotator:
    """Rotates images and flows by one `R`, building each size's sampling grid once."""

    def __init__(self, R: np.ndarray, mode: Mode) -> None:
        self.R = R
        self.mode = mode
        self._grids: dict[tuple[int, int, str], Any] = {}

    def image(self, img: np.ndarray) -> np.ndarray:
        from spherekit.views import rotation_grid

        H, W = img.shape[-2:]
        dtype = np.float64 if img.dtype == np.float64 else np.float32
        key = (H, W, np.dtype(dtype).name)
        if key not in self._grids:
            self._grids[key] = rotation_grid(self.R, H, W, dtype=dtype)
        return self._grids[key](img, self.mode)

    def flow(self, flow: np.ndarray) -> np.ndarray:
        from .convert_flow import convert_flow_array

        return convert_flow_array(flow, self.R, mode=self.mode)


def _kind(src: Path) -> str:
    """`"image"` or `"flow"` of an input file: from the extension, and for a `.png` from its content."""
    kind = file_kind(src)
    if kind == "image" and src.suffix.lower() == ".png" and is_kitti_flow(src):
        return "flow"
    return kind


def _check_pair(src: Path, dst: Path, kind: str) -> None:
    """`CLIError` when the output's extension is not of the input's kind (a `.png` output of a flow is KITTI)."""
    if file_kind(dst, png=kind) != kind:
        raise CLIError(f"{src} is {'an image' if kind == 'image' else 'a flow'}, so OUT must be one too "
                       f"(got {dst.name})")


def _process(src: Path, dst: Path, kind: str, rot: _Rotator) -> None:
    from spherekit.io import read_flow, write_flow

    if kind == "image":
        write_image(dst, rot.image(read_image(src)))
    else:
        write_flow(dst, rot.flow(read_flow(src)))


_ANGLE_OPTIONS = "--yaw/--pitch/--roll"
_OTHER_OPTIONS = "--ortho --prim --euler --axis-angle"


def _rotation(args: argparse.Namespace) -> np.ndarray:
    """The rotation of the options: exactly one of the rotation options, or any of --yaw/--pitch/--roll."""
    from spherekit.rotations import yaw_pitch_roll_to_matrix

    R = rotation_from_args(args)
    angles = [getattr(args, n, None) for n in ("yaw", "pitch", "roll")]
    if any(a is not None for a in angles):
        if R is not None:
            raise CLIError(f"argument {_ANGLE_OPTIONS}: not allowed with {_OTHER_OPTIONS}")
        if not all(np.isfinite(a) for a in angles if a is not None):
            raise CLIError(f"{_ANGLE_OPTIONS} must be finite numbers of degrees, got "
                           f"{' '.join(str(a) for a in angles if a is not None)}")
        yaw, pitch, roll = (0.0 if a is None else float(a) for a in angles)
        return np.asarray(yaw_pitch_roll_to_matrix(yaw, pitch, roll, degrees=True), dtype=np.float64)
    if R is None:
        raise CLIError(f"one of the arguments {_OTHER_OPTIONS} {_ANGLE_OPTIONS} is required")
    return R


def run(args: argparse.Namespace) -> int:
    """Handler of `spherekit rotate`."""
    from spherekit.io import FLOW_EXTENSIONS

    R = _rotation(args)
    src, dst = Path(args.input), Path(args.output)
    rot = _Rotator(R, args.mode)
    if not src.exists():
        raise CLIError(f"input not found: {src}")
    if src.is_dir():
        exts = tuple(sorted(set(IMAGE_EXTENSIONS) | set(FLOW_EXTENSIONS)))
        files, skipped = folder_inputs(src, dst, exts, force=args.force,
                                       what=f"images ({', '.join(IMAGE_EXTENSIONS)}) or flows")
        kinds = {rel: _kind(src / rel) for rel in files}
        counts = {"image": 0, "flow": 0}
        for rel in progress(files, total=len(files), desc="rotate"):
            create_parents([dst / rel])
            _process(src / rel, dst / rel, kinds[rel], rot)
            counts[kinds[rel]] += 1
        extra = f"; skipped {len(skipped)} other file(s)" if skipped else ""
        print(f"wrote {counts['image']} image(s) and {counts['flow']} flow(s) to {dst}/ "
              f"({describe_rotation(R)}{extra})")
        return 0
    if dst.is_dir():
        raise CLIError(f"IN is a file, so OUT must be a file; {dst} is a folder")
    kind = _kind(src)
    _check_pair(src, dst, kind)
    check_outputs({"OUT": dst}, inputs={"IN": src}, force=args.force)
    create_parents([dst])
    _process(src, dst, kind, rot)
    what = "KITTI flow, converted" if kind == "flow" and src.suffix.lower() == ".png" else kind
    print(f"wrote {dst} ({what}, {describe_rotation(R)})")
    return 0
