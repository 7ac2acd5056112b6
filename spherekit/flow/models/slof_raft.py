"""SLOF-RAFT: RAFT trained with SLOF's recipe (rotational augmentation and siamese rotation consistency).

The network is RAFT's, parameter for parameter (planar RAFT checkpoints load unchanged); what
differs is how it trains: `training_recipe` makes
[`SLOFRecipe`][spherekit.flow.training.slof.SLOFRecipe] its default in
[`train`][spherekit.flow.training.loop.train] (`slof=False` in
[`TrainConfig`][spherekit.flow.training.loop.TrainConfig] turns it off, and any other model takes it
with `slof=SLOFRecipe()`).
"""

from __future__ import annotations

from typing import ClassVar

from ..training.slof import SLOFRecipe
from .raft import RAFT
from .registry import register_model

__all__ = ["SLOFRAFT"]


@register_model("slof-raft", description="RAFT trained with SLOF's rotational augmentation and siamese "
                                          "rotation-consistency loss")
class SLOFRAFT(RAFT):
    """RAFT whose default training recipe is SLOF's (`training_recipe`); same arguments as `RAFT`."""

    training_recipe: ClassVar[SLOFRecipe] = SLOFRecipe()
    """the recipe `train` applies unless the configuration's `slof` says otherwise"""
