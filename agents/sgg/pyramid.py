"""The SGG's frozen features: EfficientNet-Lite0's stride-8/16/32 stages, run in ONNX Runtime.

The same ImageNet Lite0 as feat^V's ``Backbone`` (``agents/perception/backbone.py``), cut before
its 1280-channel head: the outputs of its MBConv blocks 3-4 (40 channels, stride 8), 5-10 (112,
stride 16) and 11-15 (320, stride 32), the stages a feature pyramid network reads (Lin et al.,
"Feature Pyramid Networks for Object Detection", CVPR 2017). The frame is ImageNet-normalised and
zero-padded (right and bottom) to a multiple of 32, so that the maps are exact: Lite0's static
"same" padding, computed for 224 px, is right for any multiple of 32 (a 300 px frame padded to 320
gives 40/20/10 maps; unpadded it would give 37/18/9). Measured on this 2-core CPU at 320 px
(docs/SGG.md): 20 ms per frame with one thread in ONNX Runtime.
"""

from __future__ import annotations

import importlib.metadata
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from vsgm_bench.agents.perception.backbone import (
    BACKBONE_STRIDE,
    BACKBONE_WEIGHTS,
    IMAGENET_MEAN,
    IMAGENET_STD,
    backbone_cache_dir,
    load_efficientnet,
    onnx_session,
)
from vsgm_bench.core.files import atomic_path

PYRAMID_BLOCKS = {"c3": (3, 5), "c4": (5, 11), "c5": (11, 16)}
"""Lite0's MBConv blocks [start, end) per pyramid level; blocks 0-2 (stride 4) run before c3."""
PYRAMID_CHANNELS = (40, 112, 320)
"""Channels of c3, c4, c5."""
PYRAMID_STRIDES = (8, 16, 32)
"""Input pixels per cell of c3, c4, c5."""


def padded_side(height: int, width: int) -> int:
    """Side of the square a (height, width) frame is zero-padded to: a multiple of Lite0's stride 32."""
    return -(-max(height, width) // BACKBONE_STRIDE) * BACKBONE_STRIDE


def normalise(rgbs: np.ndarray, side: int) -> torch.Tensor:
    """(B, H, W, 3) uint8 -> (B, 3, side, side) float32, ImageNet-normalised, zero-padded right and bottom."""
    x = torch.from_numpy(np.array(rgbs))  # a copy: frames may be read-only
    x = x.permute(0, 3, 1, 2).float().div_(255.0)
    x = (x - torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)) / torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return nn.functional.pad(x, (0, side - x.shape[-1], 0, side - x.shape[-2]))


class _Lite0Pyramid(nn.Module):
    """Lite0's stem and blocks returning c3, c4, c5 (what the ONNX export traces)."""

    def __init__(self):
        super().__init__()
        model = load_efficientnet()
        self.stem = nn.Sequential(model._conv_stem, model._bn0, model._swish)
        self.blocks = model._blocks

    def forward(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = self.stem(frames)
        for block in self.blocks[: PYRAMID_BLOCKS["c3"][0]]:
            x = block(x)
        levels = []
        for start, end in PYRAMID_BLOCKS.values():
            for block in self.blocks[start:end]:
                x = block(x)
            levels.append(x)
        return tuple(levels)


def export_pyramid(path: Path, side: int) -> Path:
    """Writes the pyramid (batch dimension dynamic) as ONNX to ``path``, atomically (as
    ``export_backbone`` does for feat^V's map)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings(), atomic_path(path) as partial:  # the TorchScript exporter warns about itself
        warnings.simplefilter("ignore")
        torch.onnx.export(
            _Lite0Pyramid().eval(),
            (torch.zeros(1, 3, side, side),),
            str(partial),
            dynamo=False,
            opset_version=17,
            input_names=["frames"],
            output_names=list(PYRAMID_BLOCKS),
            dynamic_axes={name: {0: "batch"} for name in ("frames", *PYRAMID_BLOCKS)},
        )
    return path


class Pyramid:
    """Frozen Lite0 pyramid in ONNX Runtime: RGB frames -> (c3, c4, c5) float32 tensors.

    The export is made once per padded side and kept in ``backbone_cache_dir()`` beside the
    backbone's; an unreadable cached file is exported again.

    Args:
        side: the padded input side (``padded_side``; 320 for 300x300 frames).
        cache_dir: where the export is kept (default ``backbone_cache_dir()``).
    """

    def __init__(self, side: int, cache_dir: Path | None = None):
        if side % BACKBONE_STRIDE:
            raise ValueError(f"the pyramid's input side must be a multiple of {BACKBONE_STRIDE}, got {side}")
        self.side = int(side)
        weights = importlib.metadata.version(BACKBONE_WEIGHTS)
        name = f"efficientnet-lite0-{weights}-pyramid-{self.side}px-torch{torch.__version__}.onnx"
        self.path = Path(cache_dir or backbone_cache_dir()) / name
        self.session = self._session()

    def _session(self):
        return onnx_session(self.path, lambda: export_pyramid(self.path, self.side))

    def features(self, images: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """(B, 3, side, side) normalised frames (``normalise``) -> (c3, c4, c5)."""
        outputs = self.session.run(None, {"frames": images.numpy()})
        return tuple(torch.from_numpy(v) for v in outputs)
