"""What a figure test checks about a PNG: it decodes, it is a picture, and it shows the colours it must.

A PNG checked only by its first bytes passes for a blank canvas; these checks
do not: the image must have content (many distinct colours, a few per cent of
non-white pixels) and contain each required colour (e.g. the red driving
wall, both ends of the density colour map, the first line colour of a curve
plot) in at least ``min_pixels`` pixels.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

WALL_RED = (1.0, 0.0, 0.0)
LINE_BLUE = (0.122, 0.467, 0.706)     # matplotlib's C0


def pixels(path) -> np.ndarray:
    from matplotlib.image import imread

    img = np.asarray(imread(str(path)), dtype=float)
    if img.max() > 1.0:
        img = img / 255.0
    return img[..., :3]


def assert_png(path, colours: Iterable[Sequence[float]] = (), tol: float = 0.08, min_pixels: int = 20,
               min_size: int = 150) -> np.ndarray:
    path = Path(path)
    assert path.is_file(), path
    img = pixels(path)
    h, w = img.shape[:2]
    assert min(h, w) >= min_size, (path, img.shape)
    flat = img.reshape(-1, 3)
    nonwhite = np.mean(np.any(flat < 0.95, axis=1))
    assert nonwhite > 0.02, (path, "blank picture", nonwhite)
    assert len(np.unique(np.round(flat * 255).astype(np.uint8), axis=0)) > 50, (path, "too few colours")
    for c in colours:
        n = int(np.sum(np.all(np.abs(flat - np.asarray(c, dtype=float)) < tol, axis=1)))
        assert n >= min_pixels, (path, "colour missing", c, n)
    return img


def viridis_ends() -> list:
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    return [cmap(0.0)[:3], cmap(1.0)[:3]]
