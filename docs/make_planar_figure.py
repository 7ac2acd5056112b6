"""The figure of docs/planar-on-sphere.md: planar flow on tangent images, merged on the sphere, against ground truth.

Run: python docs/make_planar_figure.py [--out docs/figures] [--force]

A synthetic pair with exact ground truth (`spherekit.data.render_pair`, a 6° camera rotation,
256 x 512) is seen in 80 tangent images (level 1, 52°, 96 px). Two planar models run on them:
an oracle (the exact planar flow of the rotation in every view: what the merge adds to a perfect
planar model) and OpenCV's DIS optical flow (a real planar method, no training), whose views
disagree where they overlap; DIS on the panorama itself is shown for comparison. Errors are
endpoint angles (degrees). Needs numpy, matplotlib, opencv and spherekit; prints the errors.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import cv2  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import spherekit as sk  # noqa: E402
from spherekit.data import render_pair  # noqa: E402
from spherekit.flow import planar_on_sphere  # noqa: E402
from spherekit.projections import TangentImages  # noqa: E402

OUT = Path(__file__).resolve().parent / "figures"
H, W = 256, 512


def dis_flow(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """OpenCV DIS optical flow (medium preset) of image pairs `(N, 3, h, w)` in 0..1 → `(N, 2, h, w)`."""
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    gray = lambda x: cv2.cvtColor(np.round(np.clip(np.moveaxis(x, 0, -1), 0, 1) * 255).astype(np.uint8),  # noqa: E731
                                  cv2.COLOR_RGB2GRAY)
    return np.stack([np.moveaxis(dis.calc(gray(x), gray(y), None), -1, 0) for x, y in zip(a, b)]).astype(np.float32)


def oracle(views: TangentImages, Q: np.ndarray):
    """The exact planar flow of the camera rotation `Q` in every view (it ignores the images)."""
    flows = []
    for cam in views.cameras():
        d = cam.pixel_rays(dtype=np.float64)
        x, y, _ = cam.ray_to_pixel(d @ Q)  # the content at ray d moves to Qᵀ d
        px, py = sk.pixel_grid(*cam.size, dtype=np.float64)
        flows.append(np.stack([x - px, y - py]))
    flows = np.stack(flows)
    return lambda a, b: flows.astype(a.dtype)


def endpoint_error_deg(flow: np.ndarray, gt: np.ndarray) -> np.ndarray:
    a, b = sk.endpoint_rays(np.asarray(flow, np.float64)), sk.endpoint_rays(np.asarray(gt, np.float64))
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b, axis=0), axis=0), np.sum(a * b, axis=0)))


def jumps_deg(flow: np.ndarray) -> np.ndarray:
    """The largest second difference (along a row or a column) of the endpoint displacement, in degrees:
    the flow's kinks and jumps (where views meet, for a merge that jumps)."""
    d = sk.endpoint_rays(np.asarray(flow, np.float64)) - np.moveaxis(sk.erp_rays(H, W), -1, 0)
    cols = np.linalg.norm(d - 2 * np.roll(d, 1, -1) + np.roll(d, 2, -1), axis=0)
    rows = np.zeros((H, W))
    rows[1:-1] = np.linalg.norm(d[:, 2:] - 2 * d[:, 1:-1] + d[:, :-2], axis=0)
    return np.degrees(np.maximum(cols, rows))


def angular_color(flow: np.ndarray, radius: float) -> np.ndarray:
    """The colour of a flow's motion on the sphere (east, south in radians; `radius` saturates), `(H, W, 3)`."""
    east, north = sk.flow_to_angular_velocity(np.asarray(flow, np.float64))
    return sk.flow_to_color(np.stack([east, -north]), radius).transpose(1, 2, 0)


def view_outlines(views: TangentImages) -> tuple[np.ndarray, np.ndarray]:
    """ERP pixel positions of points along every view's border."""
    S = views.S
    t = np.linspace(-0.5, S - 0.5, 4 * S)
    edge = np.concatenate([np.stack([t, np.full_like(t, v)], 1) for v in (-0.5, S - 0.5)]
                          + [np.stack([np.full_like(t, v), t], 1) for v in (-0.5, S - 0.5)])
    xs, ys = [], []
    for cam in views.cameras():
        x, y, _ = sk.ERP(H, W).ray_to_pixel(cam.pixel_to_ray(edge[:, 0], edge[:, 1]))
        xs.append(x)
        ys.append(y)
    return np.concatenate(xs), np.concatenate(ys)


def make(out: Path) -> dict[str, float]:
    Q = sk.rotations.axis_angle_to_matrix(np.radians(6.0) * np.array([0.6, 0.48, 0.64]))
    pair = render_pair(H, W, rotation=Q, seed=3, scene="objects", texture_size=128)
    gt = pair["flow"]
    views = TangentImages(96, level=1, fov_deg=52.0)
    im1, im2 = pair["image1"][None], pair["image2"][None]
    results = {
        "oracle, tangent images (hann)": planar_on_sphere(oracle(views, Q), im1, im2, views)[0][0],
        "DIS on the panorama": dis_flow(im1, im2)[0],
        "DIS, tangent images, nearest view": planar_on_sphere(dis_flow, im1, im2, views, merge="nearest")[0][0],
        "DIS, tangent images, hann merge": planar_on_sphere(dis_flow, im1, im2, views)[0][0],
    }
    errors = {k: endpoint_error_deg(f, gt) for k, f in results.items()}
    color = lambda f: angular_color(f, np.radians(8.0))  # noqa: E731
    fig, axes = plt.subplots(4, 2, figsize=(11, 12))
    xs, ys = view_outlines(views)
    axes[0, 0].imshow(np.moveaxis(pair["image1"], 0, -1))
    axes[0, 0].plot(xs, ys, ",", color="white", alpha=0.5)
    axes[0, 0].set_title("frame 1 and the 80 tangent views' borders")
    axes[0, 1].imshow(color(gt))
    axes[0, 1].set_title("ground-truth flow (6° camera rotation; colour: motion on the sphere)")
    panels = [(axes[1, 0], "oracle, tangent images (hann)"), (axes[1, 1], "DIS on the panorama"),
              (axes[2, 0], "DIS, tangent images, nearest view"), (axes[2, 1], "DIS, tangent images, hann merge")]
    for ax, key in panels:
        ax.imshow(color(results[key]))
        ax.set_title(f"{key}\nmean endpoint error {errors[key].mean():.3g}°")
    for ax, key in ((axes[3, 0], "DIS, tangent images, nearest view"), (axes[3, 1], "DIS, tangent images, hann merge")):
        im = ax.imshow(jumps_deg(results[key]), cmap="magma", vmin=0, vmax=0.15)
        ax.set_title(f"flow jumps, {key.split(', ', 2)[2]}")
    fig.colorbar(im, ax=axes[3].tolist(), shrink=0.8, label="second difference (degrees)")
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "planar_on_sphere.png", dpi=80, bbox_inches="tight")
    plt.close(fig)
    summary = {f"{k}: mean endpoint error": float(e.mean()) for k, e in errors.items()}
    summary["oracle, tangent images (hann): max endpoint error"] = float(errors["oracle, tangent images (hann)"].max())
    for key in ("DIS, tangent images, nearest view", "DIS, tangent images, hann merge"):
        summary[f"{key}: 99th percentile of the jumps"] = float(np.percentile(jumps_deg(results[key]), 99))
    return summary


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=OUT, help="output folder (default docs/figures)")
    p.add_argument("--force", action="store_true", help="overwrite an existing figure")
    args = p.parse_args(argv)
    target = args.out / "planar_on_sphere.png"
    if target.exists() and not args.force:
        p.error(f"{target} exists; pass --force to overwrite it")
    for key, value in make(args.out).items():
        print(f"{key} {value:.4g}°")


if __name__ == "__main__":
    main()
