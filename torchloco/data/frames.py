"""Fitting camera frames to the vision module's input resolution."""

from __future__ import annotations

import cv2
import numpy as np
import torch


def fit_frame(img: np.ndarray, height: int, width: int) -> np.ndarray:
    """Centre-crop ``img`` (uint8 ``[H0, W0]``) to the aspect ratio ``height / width``, then resize.

    The released pipeline centre-crops the 424 x 240 stream to 320 x 240; a simulated camera may
    render at any size. Downscaling uses area interpolation, upscaling bilinear.
    """
    if height < 1 or width < 1:
        raise ValueError(f"target resolution must be positive, got {height} x {width}")
    h0, w0 = img.shape[:2]
    if h0 * width > w0 * height:  # too tall: crop rows
        h = max(1, round(w0 * height / width))
        top = (h0 - h) // 2
        img = img[top : top + h]
    elif h0 * width < w0 * height:  # too wide: crop columns
        w = max(1, round(h0 * width / height))
        left = (w0 - w) // 2
        img = img[:, left : left + w]
    if img.shape[:2] == (height, width):
        return np.ascontiguousarray(img)
    interp = cv2.INTER_AREA if img.shape[0] > height else cv2.INTER_LINEAR
    return cv2.resize(np.ascontiguousarray(img), (width, height), interpolation=interp)


def fit_frames(pix: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """:func:`fit_frame` over a stack ``[F, H0, W0]`` (uint8) -> ``[F, height, width]``."""
    if pix.dtype != torch.uint8 or pix.dim() != 3:
        raise ValueError(f"frames must be uint8 [F, H, W], got {pix.dtype} {tuple(pix.shape)}")
    if tuple(pix.shape[1:]) == (height, width):
        return pix
    arr = pix.numpy()
    out = np.empty((arr.shape[0], height, width), dtype=np.uint8)
    for i, img in enumerate(arr):
        out[i] = fit_frame(img, height, width)
    return torch.from_numpy(out)
