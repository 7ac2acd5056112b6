"""Panoramic flow data: a synthetic ERP renderer with exact ground truth, datasets and loaders.

* Renderer (numpy, optional numba kernel): [`render_pair`][spherekit.data.render.render_pair],
  [`render_view`][spherekit.data.render.render_view],
  [`camera_flow`][spherekit.data.render.camera_flow], [`make_scene`][spherekit.data.scene.make_scene] /
  [`Scene`][spherekit.data.scene.Scene].
* torch datasets (need torch): [`SyntheticPanoramaDataset`][spherekit.data.dataset.SyntheticPanoramaDataset], and the
  loaders of the
  public datasets [`FlowScapeDataset`][spherekit.data.flowscape.FlowScapeDataset] and
  [`MPFDataset`][spherekit.data.mpf.MPFDataset] (user-supplied root), picked by name with
  [`get_dataset`][spherekit.data.registry.get_dataset]; [`register_dataset`][spherekit.data.registry.register_dataset]
  adds your own.
* Augmentations that respect the sphere: [`SphericalAugment`][spherekit.data.augment.SphericalAugment],
  [`roll_yaw`][spherekit.data.augment.roll_yaw],
  [`flip_horizontal`][spherekit.data.augment.flip_horizontal],
  [`flip_vertical`][spherekit.data.augment.flip_vertical], [`color_jitter`][spherekit.data.augment.color_jitter];
  PanoFlow's flow distortion augmentation, planar samples into ERP:
  [`distort_to_erp`][spherekit.data.distortion.distort_to_erp], [`FlowDistortion`][spherekit.data.distortion.FlowDistortion].
* [`write_dataset`][spherekit.data.writer.write_dataset] (`spherekit make-dataset` / `python -m spherekit.cli.make_dataset`):
  a synthetic dataset on disk in the FlowScape layout (numpy and pillow, no torch);
  [`sample_motion`][spherekit.data.motion.sample_motion], the random camera motions of the datasets.

See `docs/data.md`.
"""

from .augment import (
    SphericalAugment,
    color_jitter,
    flip_horizontal,
    flip_vertical,
    roll_yaw,
)
from .distortion import FlowDistortion, distort_to_erp
from .motion import sample_motion
from .registry import DatasetSpec, dataset_spec, get_dataset, list_datasets, register_dataset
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
    "DatasetSpec",
    "FlowDistortion",
    "FlowScapeDataset",
    "LayoutError",
    "MPFDataset",
    "Scene",
    "SphericalAugment",
    "SyntheticPanoramaDataset",
    "TextureAtlas",
    "camera_flow",
    "cast_rays",
    "dataset_spec",
    "distort_to_erp",
    "color_jitter",
    "flip_horizontal",
    "flip_vertical",
    "get_dataset",
    "list_datasets",
    "make_atlas",
    "make_sample",
    "make_scene",
    "make_texture",
    "read_image",
    "register_dataset",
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
