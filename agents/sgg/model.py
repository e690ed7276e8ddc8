"""The learned SGG: a small trainable decoder on the frozen Lite0 pyramid, two candidates.

Both candidates share one dense decoder (docs/SGG.md, "Design"): laterals and an FPN top-down
path over c5/c4/c3 (Lin et al., CVPR 2017) to stride 8, a 2-layer RGB stem at stride 4 for sharp
edges, a depthwise-separable fuse at stride 4, and 1x1 heads there:

* per-pixel class logits over ``BACKGROUND`` (structure and nothing) + the catalog's classes;
* per-pixel ``STATE_FLAGS`` logits, the state part of the paper's A (its affordances follow from
  the class, ``attribute_vectors``);
* ``centre`` only: an instance-centre heatmap and a 2-d offset to the instance's centre, the
  grouping of Panoptic-DeepLab (Cheng et al., CVPR 2020, its ``center_head``/``offset_head`` and
  ``group_pixels``), which separates touching objects of one class.

Instances (``group_instances``) are the per-class connected components of the predicted class map
of at least ``SGGConfig.min_pixels`` pixels; the ``centre`` candidate splits a component in which
two or more predicted centres lie, each pixel joining the centre its offset points closest to. An
instance's score is the mean max-softmax over its pixels and its state flags the mean per-pixel
probabilities. feat^V is not the SGG's job: perception pools the policy's backbone map in the mask.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import scipy.ndimage as ndi
import torch
import torch.nn.functional as F
from torch import nn

from vsgm_bench.agents.perception.backbone import onnx_session_of
from vsgm_bench.agents.perception.classes import check_vocabulary, class_vocabulary
from vsgm_bench.agents.perception.instances import SGG_TRAIN_COMMAND, Instances
from vsgm_bench.agents.sgg.pyramid import (
    PYRAMID_BLOCKS,
    PYRAMID_CHANNELS,
    PYRAMID_STRIDES,
    Pyramid,
    normalise,
    padded_side,
)
from vsgm_bench.core.files import atomic_path
from vsgm_bench.envs.catalog import STATE_FLAGS
from vsgm_bench.envs.household import MIN_VISIBLE_PIXELS

BACKGROUND = 0
"""Label of pixels that belong to no catalog object (floor, wall, robot, nothing)."""


CANDIDATES = ("dense", "centre")
"""The SGG designs: ``dense`` (per-class connected components), ``centre`` (+ Panoptic-DeepLab's
centre/offset grouping)."""

HEAD_STRIDE = 4
"""Input pixels per cell of the decoder's output maps."""

OFFSET_UNIT = 16.0
"""Pixels per unit of the offset head's output (keeps its targets near [-2, 2] for objects of 30-60 px)."""

CENTRE_NMS_KERNEL = 3
"""Window (head cells, 12 px) in which a centre must be the heatmap's maximum (Panoptic-DeepLab:
7 px at full resolution)."""


@dataclass(frozen=True)
class SGGConfig:
    """An SGG model and its training (``train_sgg``); a checkpoint keeps it."""

    candidate: str = "dense"
    """One of ``CANDIDATES``."""
    width: int = 64
    """Channels of the FPN path."""
    stem: int = 24
    """Channels of the RGB stem at stride 4."""
    fused: int = 48
    """Channels after the stride-4 fuse, read by the heads."""
    steps: int = 2000
    """Optimizer steps of a full run (the learning-rate schedule spans them)."""
    batch: int = 8
    lr: float = 3e-3
    """AdamW's peak learning rate, reached after ``warmup`` steps, then cosine decay to 0."""
    weight_decay: float = 1e-4
    warmup: int = 30
    points: int = 4096
    """Pixels per frame the loss is taken at (PointRend-style sampling: a full-resolution softmax
    costs more than the whole network), ``boundary_share`` of them on instance boundaries."""
    boundary_share: float = 0.5
    state_weight: float = 1.0
    """Weight of the state flags' BCE (taken at object pixels only)."""
    centre_weight: float = 10.0
    """Weight of the centre heatmap's MSE (``centre``; Panoptic-DeepLab uses 200 on full maps; 50
    here held the class accuracy of a 150-step run at a fifth of ``dense``'s, docs/SGG.md)."""
    offset_weight: float = 1.0
    """Weight of the offsets' L1 in ``OFFSET_UNIT``s (``centre``, object pixels only)."""
    centre_sigma: float = 8.0
    """Standard deviation (pixels) of the Gaussian around each instance centre (Panoptic-DeepLab's 8)."""
    centre_threshold: float = 0.1
    """Smallest heatmap value of a centre at inference (Panoptic-DeepLab's 0.1)."""
    min_pixels: int = MIN_VISIBLE_PIXELS
    """Smallest predicted instance (ALFRED's ``MIN_VISIBLE_PIXELS``: fewer pixels are not seen)."""
    flip: bool = True
    """Random horizontal flips in training (features are then computed per step)."""
    jitter: float = 0.0
    """Colour jitter in training: brightness and contrast scaled by a factor in [1 - j, 1 + j]."""
    checkpoint_every: int = 100
    """Steps between training checkpoints."""

    def __post_init__(self):
        if self.candidate not in CANDIDATES:
            raise ValueError(f"unknown SGG candidate {self.candidate!r}; one of {', '.join(CANDIDATES)}")
        for name in ("width", "stem", "fused", "steps", "batch", "points", "min_pixels", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"SGGConfig.{name} must be at least 1, got {getattr(self, name)}")
        if not 0 <= self.boundary_share <= 1 or not 0 <= self.jitter < 1:
            raise ValueError(
                f"boundary_share must lie in [0, 1] and jitter in [0, 1), got {self.boundary_share}, {self.jitter}"
            )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SGGConfig:
        """The config of a dict; ValueError naming keys that are not fields."""
        unknown = set(values) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown SGG config keys {sorted(unknown)}")
        return cls(**values)


def num_labels() -> int:
    """Per-pixel labels: ``BACKGROUND`` and one per catalog class (label = class index + 1)."""
    return len(class_vocabulary()) + 1


def _conv(cin: int, cout: int, kernel: int = 3, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, kernel, stride, kernel // 2, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)
    )


@dataclass(frozen=True)
class HeadOutput:
    """The decoder's stride-4 maps for a (B, 3, S, S) input: (B, *, S/4, S/4)."""

    classes: torch.Tensor
    """(B, num_labels(), h, w) class logits."""
    states: torch.Tensor
    """(B, len(STATE_FLAGS), h, w) state-flag logits."""
    centre: torch.Tensor | None
    """(B, 1, h, w) centre heatmap (``centre`` only)."""
    offset: torch.Tensor | None
    """(B, 2, h, w) (dy, dx) to the instance centre in ``OFFSET_UNIT``s (``centre`` only)."""


class Decoder(nn.Module):
    """The trainable part (see the module docstring); about 0.1 M parameters."""

    def __init__(self, config: SGGConfig):
        super().__init__()
        self.candidate = config.candidate
        self.laterals = nn.ModuleList([nn.Conv2d(c, config.width, 1) for c in PYRAMID_CHANNELS])
        self.smooth = _conv(config.width, config.width)
        self.stem = nn.Sequential(_conv(3, 16, 3, 2), _conv(16, config.stem, 3, 2))
        channels = config.width + config.stem
        self.fuse = nn.Sequential(
            nn.Conv2d(channels, channels, 3, 1, 1, groups=channels, bias=False),
            nn.BatchNorm2d(channels),
            nn.ReLU(inplace=True),
            _conv(channels, config.fused, 1),
        )
        extra = 3 if config.candidate == "centre" else 0
        self.head = nn.Conv2d(config.fused, num_labels() + len(STATE_FLAGS) + extra, 1)
        with torch.no_grad():  # centre and offset start at 0: no centre, and no early MSE swamping the classes
            self.head.weight[num_labels() + len(STATE_FLAGS) :].zero_()
            self.head.bias[num_labels() + len(STATE_FLAGS) :].zero_()

    def heads(self, image: torch.Tensor, c3: torch.Tensor, c4: torch.Tensor, c5: torch.Tensor) -> torch.Tensor:
        """The 1x1 heads' stacked stride-4 output (what ``split`` divides; what the ONNX export traces)."""
        p = self.laterals[2](c5)
        p = self.laterals[1](c4) + F.interpolate(p, size=c4.shape[-2:], mode="nearest")
        p = self.laterals[0](c3) + F.interpolate(p, size=c3.shape[-2:], mode="nearest")
        s = self.stem(image)
        p = F.interpolate(self.smooth(p), size=s.shape[-2:], mode="bilinear", align_corners=False)
        return self.head(self.fuse(torch.cat([s, p], 1)))

    def forward(self, image: torch.Tensor, c3: torch.Tensor, c4: torch.Tensor, c5: torch.Tensor) -> HeadOutput:
        return self.split(self.heads(image, c3, c4, c5))

    def split(self, out: torch.Tensor) -> HeadOutput:
        """The heads' stacked output as its maps."""
        labels, flags = num_labels(), len(STATE_FLAGS)
        centre = out[:, labels + flags : labels + flags + 1] if self.candidate == "centre" else None
        offset = out[:, labels + flags + 1 :] if self.candidate == "centre" else None
        return HeadOutput(out[:, :labels], out[:, labels : labels + flags], centre, offset)


@dataclass(frozen=True)
class DenseMaps:
    """One frame's full-resolution predictions (H, W)."""

    labels: np.ndarray
    """(H, W) int64 ``BACKGROUND`` or class index + 1."""
    confidence: np.ndarray
    """(H, W) float32 max-softmax."""
    states: np.ndarray
    """(len(STATE_FLAGS), H, W) float32 state-flag probabilities."""
    centres: np.ndarray | None
    """(K, 2) float32 (y, x) predicted instance centres (``centre`` only)."""
    offsets: np.ndarray | None
    """(2, H, W) float32 (dy, dx) pixels to the centre (``centre`` only)."""


def _upsample(t: torch.Tensor) -> torch.Tensor:
    return F.interpolate(t, scale_factor=HEAD_STRIDE, mode="bilinear", align_corners=False)


def dense_maps(out: HeadOutput, shape: tuple[int, int], centre_threshold: float) -> list[DenseMaps]:
    """Full-resolution maps of a batch: the stride-4 maps cropped to the frame's cells, upsampled x4
    (bilinear) and cropped to ``shape``. Only classes that win some stride-4 cell compete at full
    resolution (an argmax over all 78 full-resolution channels costs more than the network)."""
    height, width = shape
    cells = (-(-height // HEAD_STRIDE), -(-width // HEAD_STRIDE))
    crop = (..., slice(0, cells[0]), slice(0, cells[1]))
    full = (..., slice(0, height), slice(0, width))
    logits = out.classes[crop]
    confidence = _upsample(logits.softmax(1).amax(1, keepdim=True))[full][:, 0]
    states = _upsample(out.states[crop].sigmoid())[full]
    result = []
    for b, one in enumerate(logits):
        winners = torch.unique(one.max(0).indices)  # max(0), not argmax(0): 7x faster over dim 0 here
        if len(winners) > 1:
            labels = winners[_upsample(one[winners][None])[full][0].max(0).indices]
        else:
            labels = winners.expand(height, width)
        centres = offsets = None
        if out.centre is not None:
            heat = out.centre[crop][b : b + 1]
            peaks = (heat == F.max_pool2d(heat, CENTRE_NMS_KERNEL, 1, CENTRE_NMS_KERNEL // 2)) & (
                heat > centre_threshold
            )
            cy, cx = torch.nonzero(peaks[0, 0], as_tuple=True)
            centres = (torch.stack([cy, cx], 1).float() * HEAD_STRIDE + (HEAD_STRIDE - 1) / 2).numpy()
            offsets = (_upsample(out.offset[crop][b : b + 1])[full][0] * OFFSET_UNIT).numpy()
        result.append(DenseMaps(labels.numpy(), confidence[b].numpy(), states[b].numpy(), centres, offsets))
    return result


def _split_at_centres(component: np.ndarray, centres: np.ndarray, offsets: np.ndarray) -> list[np.ndarray]:
    """One component's pixel masks after Panoptic-DeepLab's grouping: each pixel joins the centre
    nearest to where its offset points; the component unchanged where fewer than two centres lie in it."""
    inside = [
        c
        for c in centres
        if component[min(int(round(c[0])), component.shape[0] - 1), min(int(round(c[1])), component.shape[1] - 1)]
    ]
    if len(inside) < 2:
        return [component]
    ys, xs = np.nonzero(component)
    voted = np.stack([ys + offsets[0, ys, xs], xs + offsets[1, ys, xs]], 1)
    nearest = np.argmin(((voted[:, None, :] - np.array(inside)[None]) ** 2).sum(-1), axis=1)
    parts = []
    for k in range(len(inside)):
        part = np.zeros_like(component)
        part[ys[nearest == k], xs[nearest == k]] = True
        parts.append(part)
    return parts


def group_instances(maps: DenseMaps, min_pixels: int) -> Instances:
    """A frame's instances from its dense maps (see the module docstring), in class order and, per
    class, in ``scipy.ndimage.label``'s component order."""
    ids = np.zeros(maps.labels.shape, dtype=np.int64)
    classes: list[int] = []
    # find_objects: the bounding box of each label 1, 2, ... (BACKGROUND, 0, has none), in one pass
    for label, box in enumerate(ndi.find_objects(maps.labels), start=BACKGROUND + 1):
        if box is None:
            continue
        components, count = ndi.label(maps.labels[box] == label)
        if maps.centres is None:
            inside = components > 0
            ids[box][inside] = components[inside] + len(classes)
            classes.extend([label - 1] * count)
            continue
        for k in range(1, count + 1):
            component = np.zeros(maps.labels.shape, dtype=bool)
            component[box] = components == k
            for part in _split_at_centres(component, maps.centres, maps.offsets):
                classes.append(label - 1)
                ids[part] = len(classes)
    flat, size = ids.ravel(), len(classes) + 1
    area = np.bincount(flat, minlength=size)[1:]
    keep = np.flatnonzero(area >= min_pixels)
    if not len(keep):
        return Instances.empty(maps.labels.shape)

    def mean_in_instances(values: np.ndarray) -> np.ndarray:
        return np.bincount(flat, weights=values.ravel(), minlength=size)[1:][keep] / area[keep]

    scores = mean_in_instances(maps.confidence)
    states = np.stack([mean_in_instances(flag) for flag in maps.states], 1)
    return Instances(
        ids[None] == (keep + 1)[:, None, None],
        np.array(classes, dtype=np.int64)[keep],
        np.clip(scores, 0, 1).astype(np.float32),
        np.clip(states, 0, 1).astype(np.float32),
    )


DECODER_INPUTS = ("image", *PYRAMID_BLOCKS)
"""The exported decoder's inputs: the normalised image, then the pyramid's levels (c3, c4, c5)."""


def export_decoder(decoder: Decoder, side: int) -> bytes:
    """The decoder's ``heads`` (batch dimension dynamic) for ``side``-pixel inputs as a serialised
    ONNX model: ONNX Runtime runs it 2.4x faster than PyTorch with one thread (docs/SGG.md)."""

    class Heads(nn.Module):
        def __init__(self):
            super().__init__()
            self.decoder = decoder

        def forward(self, image, c3, c4, c5):
            return self.decoder.heads(image, c3, c4, c5)

    levels = [torch.zeros(1, c, side // s, side // s) for c, s in zip(PYRAMID_CHANNELS, PYRAMID_STRIDES)]
    buffer = io.BytesIO()
    with warnings.catch_warnings(), torch.no_grad():  # the TorchScript exporter warns about itself
        warnings.simplefilter("ignore")
        torch.onnx.export(
            Heads().eval(),
            (torch.zeros(1, 3, side, side), *levels),
            buffer,
            dynamo=False,
            opset_version=17,
            input_names=list(DECODER_INPUTS),
            output_names=["heads"],
            dynamic_axes={name: {0: "batch"} for name in (*DECODER_INPUTS, "heads")},
        )
    return buffer.getvalue()


class SGGModel:
    """A trained SGG: an ``InstancePredictor`` (``agents/perception/instances.py``). The frozen
    pyramid and the decoder run in ONNX Runtime (``export_decoder``), exported on first use per
    padded side.

    Args:
        config: the model's configuration.
        decoder: its trained decoder (put in eval mode here).
        pyramid: the frozen features (default: built for the first frame's padded side).
    """

    def __init__(self, config: SGGConfig, decoder: Decoder, pyramid: Pyramid | None = None):
        self.config = config
        self.decoder = decoder.eval()
        self.class_names = class_vocabulary()
        self._pyramid = pyramid
        self._heads: tuple[int, Any] | None = None

    def pyramid(self, side: int) -> Pyramid:
        """The frozen pyramid for a padded side, built on first use."""
        if self._pyramid is None or self._pyramid.side != side:
            self._pyramid = Pyramid(side)
        return self._pyramid

    def heads(self, side: int):
        """The decoder's ONNX Runtime session for a padded side, exported on first use."""
        if self._heads is None or self._heads[0] != side:
            self._heads = (side, onnx_session_of(export_decoder(self.decoder, side)))
        return self._heads[1]

    @torch.inference_mode()
    def dense(self, rgbs: np.ndarray) -> list[DenseMaps]:
        """(B, H, W, 3) uint8 -> each frame's full-resolution maps."""
        side = padded_side(*rgbs.shape[1:3])
        image = normalise(rgbs, side)
        levels = self.pyramid(side).features(image)
        feed = dict(zip(DECODER_INPUTS, (t.numpy() for t in (image, *levels)), strict=True))
        out = self.decoder.split(torch.from_numpy(self.heads(side).run(None, feed)[0]))
        return dense_maps(out, rgbs.shape[1:3], self.config.centre_threshold)

    def predict(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> Instances:
        """The instances of one (H, W, 3) uint8 frame; ``depth`` is not an input of these candidates."""
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.dtype} of shape {rgb.shape}")
        return group_instances(self.dense(rgb[None])[0], self.config.min_pixels)


SGG_CHECKPOINT_FORMAT = "vsgm-bench-sgg-1"
"""The ``format`` entry of an SGG checkpoint (``train_sgg`` writes it)."""


def read_checkpoint(path: Path) -> dict[str, Any]:
    """An SGG checkpoint's payload.

    Raises:
        FileNotFoundError: no file at ``path`` (naming ``vsgm-bench sgg train``).
        ValueError: not an SGG checkpoint, or made for another class list or other state flags.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"no SGG checkpoint at {path}: train one with `{SGG_TRAIN_COMMAND} --frames DIR --out {path}`"
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - torch raises several kinds for a truncated or foreign file
        raise ValueError(f"{path} is not a readable SGG checkpoint: {err}") from err
    if not isinstance(payload, dict) or payload.get("format") != SGG_CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not an SGG checkpoint (format {SGG_CHECKPOINT_FORMAT!r})")
    check_vocabulary(payload["classes"], payload["state_flags"], f"SGG checkpoint {path}")
    return payload


TRAINING_ONLY_KEYS = ("optimizer", "rng")
"""Checkpoint entries only a resumed training run reads; ``export_sgg`` leaves them out."""


def export_sgg(source: Path, target: Path) -> Path:
    """Writes what prediction needs of the SGG checkpoint ``source`` to ``target``: the config,
    decoder weights, class list, state flags, seed, steps, losses and versions, without the
    training-only state (``TRAINING_ONLY_KEYS``), so the file can ship in the package and cannot be
    resumed by mistake. ``read_checkpoint``'s errors for a bad ``source``."""
    payload = read_checkpoint(source)
    shipped = {key: value for key, value in payload.items() if key not in TRAINING_ONLY_KEYS}
    shipped["source"] = str(source)
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(target) as tmp:
        torch.save(shipped, tmp)
    return target


def model_from_checkpoint(payload: dict[str, Any]) -> SGGModel:
    """The trained model of a checkpoint's payload (``read_checkpoint``)."""
    config = SGGConfig.from_dict(payload["config"])
    decoder = Decoder(config)
    decoder.load_state_dict(payload["state_dict"])
    return SGGModel(config, decoder)
