"""The input frames of the model commands (`spherekit flow`): their `(C, H, W)` shapes checked as a pair."""

from __future__ import annotations

from ._common import CLIError

__all__ = ["check_frame_pair", "erp_aspect_warning"]


def _describe(shape: tuple[int, int, int]) -> str:
    return f"{'grey' if shape[0] == 1 else 'RGB'} {shape[0]}x{shape[1]}x{shape[2]}"


def check_frame_pair(shape1: tuple[int, int, int], shape2: tuple[int, int, int]) -> None:
    """`CLIError` naming both `(C, H, W)` shapes unless the frames agree in size and in colour (both grey or both RGB).

    Examples:
        >>> check_frame_pair((3, 64, 128), (3, 64, 128))
        >>> try:
        ...     check_frame_pair((3, 64, 128), (1, 64, 128))
        ... except CLIError as exc:
        ...     print(exc)
        IMAGE1 is RGB 3x64x128 but IMAGE2 is grey 1x64x128 (C x H x W); give two colour frames or two grey ones
    """
    if shape1[1:] != shape2[1:]:
        raise CLIError(f"IMAGE1 is {shape1[1]}x{shape1[2]} but IMAGE2 is {shape2[1]}x{shape2[2]} (H x W)")
    if shape1[0] != shape2[0]:
        raise CLIError(f"IMAGE1 is {_describe(shape1)} but IMAGE2 is {_describe(shape2)} (C x H x W); "
                       "give two colour frames or two grey ones")


def erp_aspect_warning(H: int, W: int) -> str | None:
    """The warning for frames of `H x W` pixels that are not 2:1 like an ERP panorama (`W = 2 H`), else None.

    Examples:
        >>> erp_aspect_warning(64, 128) is None
        True
        >>> print(erp_aspect_warning(301, 777))
        the frames are 301x777 (H x W), not 2:1 like an ERP panorama (W = 2 H); they are read as whole spheres
    """
    if W == 2 * H:
        return None
    return f"the frames are {H}x{W} (H x W), not 2:1 like an ERP panorama (W = 2 H); they are read as whole spheres"
