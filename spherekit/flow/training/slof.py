"""SLOF's training recipe for any flow model: rotational augmentation and the siamese rotation-consistency loss.

SLOF ("Learning Omnidirectional Flow via Siamese Representation", Bhandari et al., ECCV 2022;
public code `Siam360`) trains a planar network on panoramas with two ideas, both exact here:

* **rotational augmentation**: the training pair is seen by a randomly rotated camera. Both
  frames are [`rotate_erp`][spherekit.views.rotate_erp]-ed by the same rotation `R` and the
  ground truth is [`convert_flow`][spherekit.flowfields.convert.convert_flow]-ed to that view (the flow
  of the rotated pair, ray by ray, not the flow image resampled);
* **siamese rotation consistency**: the model also runs on the pair rotated by a second random
  rotation `R2`; that flow, brought back to the first pair's view (`convert_flow(·, R2ᵀ)`),
  must agree with the flow on the first pair. As in SLOF (SimSiam's loss), the two flows are
  compared as 3D displacement fields (endpoint ray minus pixel ray), by the symmetric negative
  cosine similarity with a stop-gradient on the other side,
  `−½ [cos(a, sg(b)) + cos(b, sg(a))]` per image (each field flattened), added to the
  supervised loss with weight 1.

Rotations are drawn like SLOF's `getRandomRotationConfig`: yaw, pitch and roll each uniform in
`[0, max_angle_deg]` (intrinsic `zyx`). Differences from the public code are listed in the
baselines page (section SLOF).

`slof=SLOFRecipe()` in [`TrainConfig`][spherekit.flow.training.loop.TrainConfig] trains any registered
model this way; a model class may declare `training_recipe = SLOFRecipe()` to make it its default
(`slof-raft`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from ..._displacement import displacement
from ...errors import InputError, InputTypeError
from ...flowfields import convert_flow
from ...rotations import euler_to_matrix
from ...views import rotate_erp

__all__ = ["SLOFRecipe", "random_view_rotations", "rotate_pair", "rotation_consistency_loss"]


def random_view_rotations(n: int, max_angle_deg: float, rng: np.random.Generator) -> np.ndarray:
    """`n` rotations with yaw, pitch and roll each uniform in `[0, max_angle_deg]` degrees (intrinsic `zyx`).

    Returns:
        `(n, 3, 3)` float64 rotation matrices.
    """
    angles = rng.uniform(0.0, float(max_angle_deg), size=(int(n), 3))
    return np.asarray(euler_to_matrix(angles, "zyx", frame="intrinsic", degrees=True))


def rotate_pair(image1: torch.Tensor, image2: torch.Tensor, flow: torch.Tensor, valid: torch.Tensor | None,
                R: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The training pair seen by the camera rotated by `R`: both frames, the flow and its validity.

    Args:
        image1: `(B, C, H, W)` frame 1.
        image2: `(B, C, H, W)` frame 2.
        flow: `(B, 2, H, W)` ground-truth flow of frame 1 (pixels).
        valid: `(B, H, W)` mask (`>= 0.5` valid) or `None` (all valid).
        R: `(3, 3)` or `(B, 3, 3)` rotations (`rotate_erp`'s convention: the new view shows `I(R d)`).

    Returns:
        `(image1, image2, flow, valid)` of the rotated view: frames by `rotate_erp` (bilinear), the
        flow by `convert_flow` (the motion of every ray, expressed in the new view), and the mask
        of the pixels whose bilinear footprint is valid throughout (invalid flow is never read).
    """
    if valid is None:
        valid = torch.ones_like(flow[:, 0])
    ok = valid >= 0.5
    flow = torch.where(ok[:, None], flow, torch.zeros((), dtype=flow.dtype, device=flow.device))
    Rt = torch.as_tensor(np.asarray(R) if not isinstance(R, torch.Tensor) else R, device=flow.device)
    im1, im2 = rotate_erp(image1, Rt.to(image1.dtype)), rotate_erp(image2, Rt.to(image2.dtype))
    new_flow = convert_flow(flow, Rt.to(flow.dtype))
    cover = rotate_erp(ok.to(flow.dtype)[:, None], Rt.to(flow.dtype))[:, 0]
    return im1, im2, new_flow, (cover >= 1.0 - 1e-4).to(flow.dtype)


def rotation_consistency_loss(flow: torch.Tensor, flow_rotated: torch.Tensor, R: Any) -> torch.Tensor:
    """SLOF's siamese loss between a flow and the flow estimated on the pair rotated by `R`.

    Args:
        flow: `(B, 2, H, W)` flow estimated on the pair.
        flow_rotated: `(B, 2, H, W)` flow estimated on the pair rotated by `R` (`rotate_pair`).
        R: `(3, 3)` or `(B, 3, 3)` rotations.

    Returns:
        The scalar `−½ [cos(a, sg(b)) + cos(b, sg(a))]` averaged over the batch, `a` and `b` the
        flattened 3D displacement fields of `flow` and of `flow_rotated` brought back to the
        pair's view (`convert_flow(flow_rotated, Rᵀ)`); `sg` stops the gradient. It is −1 when
        the two agree up to a positive factor.
    """
    Rt = torch.as_tensor(np.asarray(R) if not isinstance(R, torch.Tensor) else R, device=flow.device)
    back = convert_flow(flow_rotated, Rt.to(flow_rotated.dtype).transpose(-1, -2))
    eye = torch.eye(3, dtype=flow.dtype, device=flow.device)
    a = displacement(flow, eye).flatten(1)  # endpoint ray minus pixel ray (SLOF's get3DFlow, without cancellation)
    b = displacement(back, eye.to(back.dtype)).flatten(1)
    sim = F.cosine_similarity(a, b.detach(), dim=1) + F.cosine_similarity(b, a.detach(), dim=1)
    return -0.5 * sim.mean()


@dataclass(frozen=True)
class SLOFRecipe:
    """SLOF's recipe as a training option (`slof=` of [`TrainConfig`][spherekit.flow.training.loop.TrainConfig]).

    Attributes:
        weight: weight of the rotation-consistency loss added to the supervised loss (1 in SLOF).
        max_angle_deg: yaw, pitch and roll of the random rotations are uniform in `[0, max_angle_deg]`
            degrees (180 in SLOF), in `(0, 360]`.
        augment: also rotate the supervised pair (frames and ground truth) by a random rotation
            (SLOF's "double rotation"); `False` supervises the pair as given.
    """

    weight: float = 1.0
    max_angle_deg: float = 180.0
    augment: bool = True

    def __post_init__(self) -> None:
        for name in ("weight", "max_angle_deg"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise InputTypeError(f"SLOFRecipe.{name} must be a finite number, got {v!r}")
        if self.weight < 0:
            raise InputError(f"SLOFRecipe.weight must be >= 0, got {self.weight}")
        if not 0 < self.max_angle_deg <= 360:
            raise InputError(f"SLOFRecipe.max_angle_deg must be in (0, 360], got {self.max_angle_deg}")
        if not isinstance(self.augment, bool):
            raise InputTypeError(f"SLOFRecipe.augment must be True or False, got {self.augment!r}")

    def prepare(self, image1: torch.Tensor, image2: torch.Tensor, flow: torch.Tensor, valid: torch.Tensor | None,
                rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None,
                                                   tuple[torch.Tensor, torch.Tensor, np.ndarray]]:
        """The supervised pair (rotated if `augment`) and the siamese pair `(image1, image2, R2)` rotated from it."""
        B = image1.shape[0]
        if self.augment:
            image1, image2, flow, valid = rotate_pair(image1, image2, flow, valid,
                                                      random_view_rotations(B, self.max_angle_deg, rng))
        R2 = random_view_rotations(B, self.max_angle_deg, rng)
        R2t = torch.as_tensor(R2, device=image1.device, dtype=image1.dtype)
        return image1, image2, flow, valid, (rotate_erp(image1, R2t), rotate_erp(image2, R2t), R2)

    def consistency(self, model: Any, outputs: Any, siamese: tuple[torch.Tensor, torch.Tensor, np.ndarray],
                    iters: int, dual_view: bool) -> tuple[torch.Tensor, dict[str, float]]:
        """The weighted consistency loss of `outputs = model(pair)` against `model` run on the siamese pair."""
        im1, im2, R2 = siamese
        rotated = model(im1, im2, iters=iters)
        final, final_rot = (outputs[0][-1], rotated[0][-1]) if dual_view else (outputs[-1], rotated[-1])
        loss = rotation_consistency_loss(final, final_rot, R2)
        return self.weight * loss, {"slof_consistency": float(loss.item())}
