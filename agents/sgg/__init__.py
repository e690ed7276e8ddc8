"""The learned SGG (issue 15 item 2; docs/SGG.md): instances with mask, class, score and state
flags from an RGB frame, the VSGM paper's SGG(I_t^rgb) (§3, Figure 2) trained on simulator frames.

* ``pyramid``: the frozen EfficientNet-Lite0 pyramid in ONNX Runtime;
* ``model``: the decoder, the two candidates (``dense``, ``centre``) and their instance grouping;
* ``train``: ``train_sgg``, seeded and resumable;
* ``evaluate``: ``evaluate_sgg``, COCO mask AP (pycocotools), per-class IoU, state-flag accuracy.
"""

from __future__ import annotations

from pathlib import Path

from vsgm_bench.agents.perception.frames import FrameSet
from vsgm_bench.agents.perception.instances import InstancePredictor
from vsgm_bench.agents.sgg.evaluate import SGGEvaluation, evaluate_sgg
from vsgm_bench.agents.sgg.model import (
    CANDIDATES,
    SGGConfig,
    SGGModel,
    export_sgg,
    model_from_checkpoint,
    read_checkpoint,
)
from vsgm_bench.agents.sgg.train import TrainResult, train_sgg
from vsgm_bench.envs.catalog import assets_dir

DEFAULT_SGG = "sgg.pt"
"""The shipped SGG's file name in ``assets/sgg/``."""


def default_sgg_path() -> Path:
    """``assets/sgg/sgg.pt``: the SGG ``load_sgg`` loads by default."""
    return assets_dir() / "sgg" / DEFAULT_SGG


def load_sgg(path: Path | None = None) -> InstancePredictor:
    """The trained SGG at ``path`` (default ``default_sgg_path()``).

    Raises:
        FileNotFoundError: no checkpoint there (naming ``vsgm-bench sgg train``).
        ValueError: a file that is not an SGG checkpoint, or one whose class list differs from
            ``class_vocabulary()`` or whose state flags differ from ``STATE_FLAGS``.
    """
    return model_from_checkpoint(read_checkpoint(Path(path) if path is not None else default_sgg_path()))


__all__ = [
    "CANDIDATES",
    "DEFAULT_SGG",
    "FrameSet",
    "SGGConfig",
    "SGGEvaluation",
    "SGGModel",
    "TrainResult",
    "default_sgg_path",
    "evaluate_sgg",
    "export_sgg",
    "load_sgg",
    "train_sgg",
]
