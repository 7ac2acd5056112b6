"""Shared fixtures of the planar-baseline tests (GMA, SKFlow): official references and the half-turn check."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pytest

from tests.conftest import fixture_path

if TYPE_CHECKING:  # torch is optional: the test modules importorskip it before using these fixtures
    import torch


@dataclass
class OfficialReference:
    """One model's official fixtures: `<name>_forward.npz` arrays, its float32 weights and the manifest rows."""

    arrays: dict[str, np.ndarray]
    state_dict: dict[str, torch.Tensor]
    manifest: list[tuple[str, str, str]]

    def manifest_mismatches(self, model: torch.nn.Module) -> list[str]:
        """Rows where `model.state_dict()` differs from the manifest (key, `AxB` shape, dtype, order)."""
        ours = [(k, "x".join(map(str, v.shape)), str(v.dtype).replace("torch.", ""))
                for k, v in model.state_dict().items()]
        bad = [f"{a} != {b}" for a, b in zip(ours, self.manifest, strict=False) if a != b]
        if len(ours) != len(self.manifest):
            bad.append(f"{len(ours)} entries, manifest {len(self.manifest)}")
        return bad

    def parity_errors(self, model: torch.nn.Module) -> dict[str, float]:
        """Load the fixture weights (strict) and return the max abs error (px) of every official output."""
        import torch

        model.load_state_dict(self.state_dict, strict=True)
        model.eval()
        im1, im2 = (torch.from_numpy(self.arrays[k]) for k in ("image1", "image2"))
        iters = int(self.arrays["iters"])
        with torch.no_grad():
            preds = model(im1, im2, iters=iters)
            low, up = model(im1, im2, iters=iters, test_mode=True)
        errs = {f"flow_iters[{i}]": float(np.abs(p[0].numpy() - self.arrays["flow_iters"][i]).max())
                for i, p in enumerate(preds)}
        errs["test_flow_low"] = float(np.abs(low.numpy() - self.arrays["test_flow_low"]).max())
        errs["test_flow_up"] = float(np.abs(up.numpy() - self.arrays["test_flow_up"]).max())
        return errs


@pytest.fixture(scope="session")
def official_reference() -> Callable[[str], OfficialReference]:
    """Factory: `"gma"` / `"skflow"` → its `OfficialReference` (skips without the fixtures; cached)."""
    cache: dict[str, OfficialReference] = {}

    def get(name: str) -> OfficialReference:
        import torch

        if name not in cache:
            with np.load(fixture_path(f"{name}_forward.npz")) as f:
                arrays = {k: f[k] for k in f.files}
            sd = {k[3:]: torch.from_numpy(v) for k, v in arrays.items() if k.startswith("sd.")}
            sd = {k: (v.float() if v.is_floating_point() else v) for k, v in sd.items()}
            lines = fixture_path(f"{name}_state_dict_manifest.tsv").read_text().splitlines()
            rows = [tuple(line.split("\t")) for line in lines[1:] if line.strip()]
            cache[name] = OfficialReference(arrays, sd, rows)  # type: ignore[arg-type]
        return cache[name]

    return get


def image_pair(B: int, H: int, W: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Random `(B, 3, H, W)` frames in 0..255; the second is the first moved 2 columns plus noise."""
    import torch

    g = torch.Generator().manual_seed(seed)
    im1 = torch.rand(B, 3, H, W, generator=g) * 255
    return im1, (im1.roll(2, -1) + torch.rand(B, 3, H, W, generator=g) * 5).clamp(0, 255)


@pytest.fixture(scope="session")
def pair() -> Callable[..., tuple[torch.Tensor, torch.Tensor]]:
    """`image_pair` as a fixture (so test modules need not import this conftest)."""
    return image_pair


def with_attention(cls: type, geometry: str = "spherical", seed: int = 2) -> torch.nn.Module:
    """A seeded `cls(geometry=...)` (GMA, SKFlow) with aggregation weight `gamma = 0.5` (attention on)."""
    import torch

    torch.manual_seed(seed)
    model = cls(geometry=geometry)
    with torch.no_grad():
        model.update_block.aggregator.gamma.fill_(0.5)
    return model


@pytest.fixture(scope="session")
def half_turn_errors() -> Callable[[type], dict[str, float]]:
    """Factory: model class → `{geometry: max |flow(roll(im, W/2)) − roll(flow(im), W/2)|}` in px.

    Both geometries share the same random weights (attention on), 2 iterations on a 128 x 256 pair.
    """
    import torch

    im1, im2 = image_pair(1, 128, 256, seed=3)
    half = im1.shape[-1] // 2

    def errors(cls: type) -> dict[str, float]:
        out = {}
        for geometry in ("spherical", "official"):
            model = with_attention(cls, geometry).eval()
            with torch.no_grad():
                f = model(im1, im2, iters=2)[-1]
                fr = model(im1.roll(half, -1), im2.roll(half, -1), iters=2)[-1]
            out[geometry] = (fr - f.roll(half, -1)).abs().max().item()
        return out

    return errors


@pytest.fixture(scope="session")
def parameters_without_gradient() -> Callable[[type], list[str]]:
    """Factory: model class → trainable parameters whose gradient is missing, zero or not finite after one backward."""

    def names(cls: type) -> list[str]:
        model = with_attention(cls, seed=1).train()
        im1, im2 = image_pair(1, 64, 128)
        sum(f.abs().mean() for f in model(im1, im2, iters=2)).backward()
        return [n for n, p in model.named_parameters()
                if p.requires_grad and (p.grad is None or not p.grad.isfinite().all() or not p.grad.any())]

    return names
