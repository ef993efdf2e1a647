"""Our ShuffleNetV2 feature extractor, the backbone of the vision module ``g_i``
(:mod:`torchloco.modules.vision`).

It follows torchvision's ShuffleNetV2 layer for layer up to ``conv5`` (torchvision does not import here), so
its parameter count equals torchvision's minus the fc: 341,792 at x0.5 and 1,253,604 at x1.0.
"""

from __future__ import annotations

import torch
from torch import nn

STAGE_OUT_CHANNELS = {
    "0.5": (24, 48, 96, 192, 1024),
    "1.0": (24, 116, 232, 464, 1024),
    "1.5": (24, 176, 352, 704, 1024),
    "2.0": (24, 244, 488, 976, 2048),
}
"""ShuffleNetV2 channels per stage (conv1, stage2, stage3, stage4, conv5) by width multiplier."""
STAGE_REPEATS = (4, 8, 4)


def channel_shuffle(x: torch.Tensor, groups: int = 2) -> torch.Tensor:
    """Interleave the channels of ``groups`` groups (``[B, C, H, W]``)."""
    b, c, h, w = x.shape
    return x.view(b, groups, c // groups, h, w).transpose(1, 2).reshape(b, c, h, w)


def _dw(channels: int, stride: int) -> nn.Conv2d:
    return nn.Conv2d(channels, channels, 3, stride, 1, groups=channels, bias=False)


class ShuffleUnit(nn.Module):
    """ShuffleNetV2 unit: split (stride 1) or downsample (stride 2), two branches, concat, shuffle."""

    def __init__(self, inp: int, oup: int, stride: int):
        super().__init__()
        if stride not in (1, 2):
            raise ValueError(f"stride must be 1 or 2, got {stride}")
        half = oup // 2
        if stride == 1 and inp != oup:
            raise ValueError(f"a stride-1 unit keeps its channels, got {inp} -> {oup}")
        self.stride = stride
        if stride == 2:
            self.branch1 = nn.Sequential(
                _dw(inp, 2), nn.BatchNorm2d(inp),
                nn.Conv2d(inp, half, 1, bias=False), nn.BatchNorm2d(half), nn.ReLU(inplace=True),
            )  # fmt: skip
        else:
            self.branch1 = nn.Sequential()
        self.branch2 = nn.Sequential(
            nn.Conv2d(inp if stride == 2 else half, half, 1, bias=False), nn.BatchNorm2d(half), nn.ReLU(inplace=True),
            _dw(half, stride), nn.BatchNorm2d(half),
            nn.Conv2d(half, half, 1, bias=False), nn.BatchNorm2d(half), nn.ReLU(inplace=True),
        )  # fmt: skip

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.stride == 1:
            a, b = x.chunk(2, dim=1)
            out = torch.cat((a, self.branch2(b)), 1)
        else:
            out = torch.cat((self.branch1(x), self.branch2(x)), 1)
        return channel_shuffle(out, 2)


class ShuffleNetV2Features(nn.Module):
    """ShuffleNetV2 up to ``conv5`` (no global pool, no fc): ``[B, C_in, H, W] -> [B, 1024, ⌈H/32⌉, ⌈W/32⌉]``.

    Args:
        width_mult: ``"0.5"``, ``"1.0"``, ``"1.5"`` or ``"2.0"``.
        in_channels: input channels (3: three stacked grayscale frames).
    """

    def __init__(self, width_mult: str = "0.5", in_channels: int = 3):
        super().__init__()
        width_mult = width_key(width_mult)
        ch = STAGE_OUT_CHANNELS[width_mult]
        self.out_channels = ch[-1]
        self.conv1 = nn.Sequential(
            nn.Conv2d(in_channels, ch[0], 3, 2, 1, bias=False), nn.BatchNorm2d(ch[0]), nn.ReLU(inplace=True)
        )
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        stages, inp = [], ch[0]
        for repeats, oup in zip(STAGE_REPEATS, ch[1:4]):
            stages.append(
                nn.Sequential(ShuffleUnit(inp, oup, 2), *[ShuffleUnit(oup, oup, 1) for _ in range(repeats - 1)])
            )
            inp = oup
        self.stage2, self.stage3, self.stage4 = stages
        self.conv5 = nn.Sequential(nn.Conv2d(inp, ch[4], 1, bias=False), nn.BatchNorm2d(ch[4]), nn.ReLU(inplace=True))

    @staticmethod
    def feature_size(height: int, width: int) -> tuple[int, int]:
        """Spatial size of the output for an ``height x width`` input (five stride-2 halvings, rounding up)."""
        h, w = height, width
        for _ in range(5):
            h, w = (h - 1) // 2 + 1, (w - 1) // 2 + 1
        return h, w

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.maxpool(self.conv1(x))
        return self.conv5(self.stage4(self.stage3(self.stage2(x))))


def width_key(width_mult) -> str:
    """The canonical width multiplier (``"0.5"``, ...) of ``width_mult``; a clear error for another one."""
    key = f"{float(width_mult):.1f}"
    if key not in STAGE_OUT_CHANNELS:
        raise ValueError(f"ShuffleNetV2 width {width_mult!r}, expected one of {sorted(STAGE_OUT_CHANNELS)}")
    return key
