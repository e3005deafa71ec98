"""Pixel statistics of a browser screenshot, computed by the browser itself
(it decodes the PNG into a canvas): no image library needed."""

from __future__ import annotations

import base64
from typing import Any

_STATS = """async ([src, colours, tolerance]) => {
  const img = new Image();
  await new Promise((ok, fail) => { img.onload = ok; img.onerror = fail; img.src = src; });
  const canvas = document.createElement("canvas");
  canvas.width = img.width; canvas.height = img.height;
  const ctx = canvas.getContext("2d", { willReadFrequently: true });
  ctx.drawImage(img, 0, 0);
  const px = ctx.getImageData(0, 0, img.width, img.height).data;
  const want = colours.map(c => [1, 3, 5].map(i => parseInt(c.slice(i, i + 2), 16)));
  const near = want.map(() => 0);
  let sum = 0, sum2 = 0;
  const n = px.length / 4;
  for (let p = 0; p < px.length; p += 4) {
    const grey = (px[p] + px[p + 1] + px[p + 2]) / 3;
    sum += grey; sum2 += grey * grey;
    want.forEach((w, k) => {
      if (Math.abs(px[p] - w[0]) <= tolerance && Math.abs(px[p + 1] - w[1]) <= tolerance &&
          Math.abs(px[p + 2] - w[2]) <= tolerance) near[k] += 1;
    });
  }
  const mean = sum / n;
  return { std: Math.sqrt(Math.max(sum2 / n - mean * mean, 0)), shares: near.map(k => k / n) };
}"""


def pixel_stats(browser: Any, png: bytes, colours: list[str], tolerance: int = 40) -> dict[str, Any]:
    """``{"std": grey-level spread, "shares": [share of pixels near each #rrggbb colour]}``."""
    page = browser.new_page()
    try:
        src = "data:image/png;base64," + base64.b64encode(png).decode()
        return page.evaluate(_STATS, [src, colours, tolerance])
    finally:
        page.close()
