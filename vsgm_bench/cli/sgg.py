"""``vsgm-bench sgg ...``: the learned SGG's labelled frames, training, export and evaluation
(docs/SGG.md)."""

from __future__ import annotations

from pathlib import Path

import typer

from vsgm_bench.cli.common import RayAddress, Workers, check_ray, clocked_progress, fail, writable_dir

app = typer.Typer(help="The learned SGG (docs/SGG.md): labelled frames, training, evaluation.", no_args_is_help=True)


@app.command("data")
def sgg_data(
    split: str = typer.Option(
        ..., help="Whose floor plans: train for training, valid_seen / valid_unseen for evaluation only."
    ),
    frames: int = typer.Option(..., help="Frames in the set (a resumed run must ask the same)."),
    out: Path = typer.Option(..., help="The frame-set folder (docs/SGG.md's format); an unfinished one resumes."),
    seed: int = typer.Option(0, help="The set's seed: frame k depends only on (seed, split, k)."),
    workers: Workers = 1,
    ray: RayAddress = None,
) -> None:
    """Renders labelled frames (RGB, depth, instance masks with class, attributes and state flags)
    along listed expert trajectories and at random poses with varied object states, for the SGG;
    resumable (also after kill -9); writes DIR/coco.json when complete."""
    from tqdm import tqdm

    from vsgm_bench.core.runtime import configure_threads
    from vsgm_bench.core.workers import RayAddressError, WorkerFailed
    from vsgm_bench.data.sgg import check_settings, render_frames

    try:
        check_settings(split, frames, seed)
    except ValueError as err:
        fail(str(err))
    writable_dir(out)
    check_ray(ray)
    configure_threads()
    with tqdm(total=frames, desc=f"sgg frames of {split}", unit="frame") as bar:
        try:  # the clock (rate, ETA) starts with the rendering, not the env build
            summary = render_frames(
                split, frames, out, seed=seed, progress=clocked_progress(bar), workers=workers, ray_address=ray
            )
        except (ValueError, RayAddressError, WorkerFailed) as err:
            fail(str(err))
    typer.echo(
        f"{summary.frames} frames in {out} ({summary.written} written this run, "
        f"{summary.frames_per_second:.1f} frames/s, {summary.bytes_per_frame / 1e3:.1f} kB per frame); "
        f"COCO file {out / 'coco.json'}"
    )


@app.command("train")
def sgg_train(
    frames: Path = typer.Option(..., help="A training frame set (`vsgm-bench sgg data --split train`)."),
    out: Path = typer.Option(..., help="The checkpoint file; an existing one of the same settings is continued."),
    candidate: str = typer.Option("dense", help="The design: dense (connected components) or centre (+ centres)."),
    steps: int = typer.Option(2000, min=1, help="Optimizer steps of the whole run (the schedule spans them)."),
    minutes: float | None = typer.Option(None, min=0, help="Stop this call after so many minutes; rerun to go on."),
    seed: int = typer.Option(0),
    width: int | None = typer.Option(None, min=1, help="Channels of the decoder's FPN path [default: SGGConfig's]."),
    stem: int | None = typer.Option(None, min=1, help="Channels of the RGB stem at stride 4 [default: SGGConfig's]."),
    fused: int | None = typer.Option(None, min=1, help="Channels of the stride-4 fuse [default: SGGConfig's]."),
    batch: int | None = typer.Option(None, min=1, help="Frames per optimizer step [default: SGGConfig's]."),
    threads: int = typer.Option(1, min=1, help="torch and ONNX Runtime threads (training renders nothing)."),
) -> None:
    """Trains the SGG's decoder on a frame set (docs/SGG.md); seeded, resumable (checkpoints every
    100 steps; a rerun with the same settings continues)."""
    import torch

    from vsgm_bench.agents.perception.frames import FrameSet
    from vsgm_bench.agents.sgg import SGGConfig, train_sgg
    from vsgm_bench.core.runtime import configure_threads

    configure_threads()
    torch.set_num_threads(threads)
    sizes = {"width": width, "stem": stem, "fused": fused, "batch": batch}
    try:
        config = SGGConfig(candidate=candidate, steps=steps, **{k: v for k, v in sizes.items() if v is not None})
        FrameSet(frames).check()  # every PNG and mask read once: a damaged one fails now, not mid-run
        result = train_sgg(frames, out, config, seed=seed, minutes=minutes)
    except (FileNotFoundError, ValueError) as err:
        fail(str(err))
    state = "finished" if result.finished else "stopped (rerun to continue)"
    recent = result.losses[-50:]
    typer.echo(
        f"{out}: {result.step}/{result.steps} steps {state}, last-50 loss {sum(recent) / len(recent):.3f}, "
        f"{result.seconds_per_step:.3f} s/step"
    )


@app.command("export")
def sgg_export(
    checkpoint: Path = typer.Argument(..., help="A trained SGG checkpoint (`vsgm-bench sgg train --out`)."),
    out: Path | None = typer.Option(
        None, help="Output file (default: the package's assets/sgg/sgg.pt, the one the sgg perception loads)."
    ),
) -> None:
    """Slims a trained SGG checkpoint for shipping: no optimizer or random-stream state."""
    from vsgm_bench.agents.sgg import default_sgg_path, export_sgg

    target = out or default_sgg_path()
    writable_dir(target.parent)
    try:
        export_sgg(checkpoint, target)
    except (FileNotFoundError, ValueError) as err:
        fail(str(err))
    typer.echo(f"wrote {target} ({target.stat().st_size / 1e6:.1f} MB)")


@app.command("eval")
def sgg_eval(
    model: Path = typer.Option(..., help="An SGG checkpoint (`vsgm-bench sgg train`)."),
    frames: Path = typer.Option(..., help="A frame set to evaluate on (valid_seen / valid_unseen)."),
    out: Path = typer.Option(..., help="Folder for metrics.json and predictions.png."),
) -> None:
    """COCO mask AP / AP50 / AP_s,m,l and AP over objects >= 100 px (pycocotools), per-class IoU and
    state-flag accuracy of an SGG on a frame set, and a picture of predictions beside ground truth."""
    from vsgm_bench.agents.sgg import evaluate_sgg, load_sgg
    from vsgm_bench.core.runtime import configure_threads

    configure_threads()
    writable_dir(out)
    try:
        result = evaluate_sgg(load_sgg(model), frames, out)
    except (FileNotFoundError, ValueError) as err:
        fail(str(err))
    typer.echo(
        f"{frames}: {result.frames} frames, {result.instances} objects; "
        f"segm AP {result.ap:.3f}, AP50 {result.ap50:.3f} (>= 100 px: {result.ap_ge100:.3f} / "
        f"{result.ap50_ge100:.3f}), mIoU {result.mean_iou:.3f}, "
        f"{result.ms_per_frame:.0f} ms/frame; wrote {out / 'metrics.json'}, {out / 'predictions.png'}"
    )
