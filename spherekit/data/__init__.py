"""Panoramic flow data: a synthetic ERP renderer with exact ground truth, datasets and loaders.

* Renderer (numpy, optional numba kernel): :func:`render_pair`, :func:`render_view`,
  :func:`camera_flow`, :func:`make_scene` / :class:`Scene`.
* torch datasets (need torch): :class:`SyntheticPanoramaDataset`, and the loaders of the
  public datasets :class:`FlowScapeDataset` and :class:`MPFDataset` (user-supplied root).
* Augmentations that respect the sphere: :class:`SphericalAugment`, :func:`roll_yaw`,
  :func:`flip_horizontal`, :func:`flip_vertical`, :func:`color_jitter`.
* :func:`write_dataset` (``spherekit make-dataset`` / ``python -m spherekit.data.writer``):
  a synthetic dataset on disk in the FlowScape layout (numpy and pillow, no torch);
  :func:`sample_motion`, the random camera motions of the datasets.

See `docs/data.md`.
"""

from .augment import (
    SphericalAugment,
    color_jitter,
    flip_horizontal,
    flip_vertical,
    roll_yaw,
)
from .motion import sample_motion
from .render import camera_flow, render_pair, render_view
from .scene import SCENE_KINDS, Scene, cast_rays, make_scene
from .textures import TextureAtlas, make_atlas, make_texture

_LAZY = {  # imported on first use: the datasets need torch (and pillow for the file loaders), the writer pillow
    "SyntheticPanoramaDataset": "dataset",
    "FlowScapeDataset": "flowscape", "FLOWSCAPE_SCENES": "flowscape",
    "MPFDataset": "mpf", "MPF_SPLITS": "mpf", "MPF_TEST_PAIRS": "mpf",
    "LayoutError": "_common", "read_image": "_common", "make_sample": "_common",
    "write_dataset": "writer",
}

__all__ = [
    "FLOWSCAPE_SCENES",
    "MPF_SPLITS",
    "MPF_TEST_PAIRS",
    "SCENE_KINDS",
    "FlowScapeDataset",
    "LayoutError",
    "MPFDataset",
    "Scene",
    "SphericalAugment",
    "SyntheticPanoramaDataset",
    "TextureAtlas",
    "camera_flow",
    "cast_rays",
    "color_jitter",
    "flip_horizontal",
    "flip_vertical",
    "make_atlas",
    "make_sample",
    "make_scene",
    "make_texture",
    "read_image",
    "render_pair",
    "render_view",
    "roll_yaw",
    "sample_motion",
    "write_dataset",
]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
