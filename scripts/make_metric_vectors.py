#!/usr/bin/env python3
"""Regenerates the PSNR/SSIM reference vectors under src/eval/testdata/.

The images are small and deterministic (numpy's PCG64 with fixed seeds); they are saved as 8-bit
PNG and the metrics are computed by scikit-image on the PNGs *as read back*, so the Rust tests
(src/eval/metrics.rs) load exactly the same pixels. SSIM uses the settings homer reproduces:
gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1, channel_axis=2.

Usage: python3 -m venv /tmp/venv && /tmp/venv/bin/pip install scikit-image
       /tmp/venv/bin/python scripts/make_metric_vectors.py
"""

import json
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage as ndi
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

OUT = Path(__file__).resolve().parent.parent / "src" / "eval" / "testdata"


def textured(rng, h, w):
    """Smooth colour gradients plus stripes and noise: structure at several scales."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    base = np.stack(
        [
            0.5 + 0.3 * np.sin(x / 3.0) * np.cos(y / 5.0),
            0.4 + 0.3 * ((x // 4 + y // 4) % 2),
            0.2 + 0.6 * x / w,
        ],
        axis=2,
    )
    return np.clip(base + 0.08 * rng.standard_normal((h, w, 3)), 0.0, 1.0)


def save(img, name):
    arr = np.round(np.clip(img, 0.0, 1.0) * 255.0).astype(np.uint8)
    Image.fromarray(arr, "RGB").save(OUT / name)
    return np.asarray(Image.open(OUT / name).convert("RGB"), dtype=np.float64) / 255.0


def ssim(a, b):
    return float(
        structural_similarity(
            a,
            b,
            channel_axis=2,
            data_range=1.0,
            gaussian_weights=True,
            sigma=1.5,
            use_sample_covariance=False,
        )
    )


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20261213)
    cases = []

    # 32×24: additive noise.
    a = textured(rng, 24, 32)
    b = a + 0.05 * rng.standard_normal(a.shape)
    cases.append(("noise_32x24", a, b))
    # 40×40: Gaussian blur.
    a = textured(rng, 40, 40)
    b = ndi.gaussian_filter(a, sigma=(1.2, 1.2, 0))
    cases.append(("blur_40x40", a, b))
    # 40×40: one-pixel shift with a brightness change.
    a = textured(rng, 40, 40)
    b = np.roll(a, shift=(1, 2), axis=(0, 1)) * 0.9 + 0.05
    cases.append(("shift_40x40", a, b))

    box = {"x0": 5, "y0": 7, "x1": 30, "y1": 33}
    yy, xx = np.mgrid[0:40, 0:40]
    disc = (xx - 22.0) ** 2 + (yy - 17.0) ** 2 <= 11.0**2
    mask_img = Image.fromarray((disc * 255).astype(np.uint8), "L")
    mask_img.save(OUT / "disc_40x40_mask.png")

    vectors = []
    for name, a, b in cases:
        a = save(a, f"{name}_a.png")
        b = save(b, f"{name}_b.png")
        entry = {
            "name": name,
            "a": f"{name}_a.png",
            "b": f"{name}_b.png",
            "psnr": float(peak_signal_noise_ratio(a, b, data_range=1.0)),
            "ssim": ssim(a, b),
        }
        if a.shape[:2] == (40, 40):
            ca = a[box["y0"] : box["y1"] + 1, box["x0"] : box["x1"] + 1]
            cb = b[box["y0"] : box["y1"] + 1, box["x0"] : box["x1"] + 1]
            entry["box"] = box
            entry["psnr_box"] = float(peak_signal_noise_ratio(ca, cb, data_range=1.0))
            entry["ssim_box"] = ssim(ca, cb)
            entry["mask"] = "disc_40x40_mask.png"
            # PSNR over the mask's pixels only (all three channels of each masked pixel).
            mse = float(np.mean((a[disc] - b[disc]) ** 2))
            entry["psnr_masked"] = float(10.0 * np.log10(1.0 / mse))
        vectors.append(entry)

    (OUT / "metric_vectors.json").write_text(json.dumps(vectors, indent=2) + "\n")
    print(json.dumps(vectors, indent=2))


if __name__ == "__main__":
    main()
