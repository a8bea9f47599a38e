"""``hand-retarget train-hpe``: train the depth hand pose network (also ``python -m hand_pose_estimator.train``).

Data (``datasets``): ``--data synthetic`` renders ``--samples`` training frames (plus validation and
held-out test frames from other seeds: unseen hand shapes and trajectories) on the fly, in
``--workers`` processes, cached as crops under ``--cache``; ``--data folder PATH`` reads a real dataset
(NYU/ICVL-style labels file + 16-bit PNGs, see ``datasets``) and holds out ``--val-fraction`` of it.
``--resume CKPT`` starts from a checkpoint's weights (fine-tuning, e.g. the shipped model on real data).

The learning rate follows a cosine from ``--lr`` to 1 % of it over the run; with ``--time-limit`` the
schedule's progress is the larger of the epoch fraction and the elapsed fraction of the limit, so a
run cut short by the limit still ends annealed. Every ``--val-every`` epochs: the mean joint error on
the validation crops, and the checkpoint is written (so an interrupted run leaves a usable file). At
the end the estimator (two passes, as the node runs it) is evaluated end-to-end on the held-out test
frames and ``<out>.json`` gets the command, seed, data sizes, accuracy and wall times.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from hand_pose_estimator.accuracy import joint_errors, summarize
from hand_pose_estimator.datasets import CropSet, FolderSource, Subset, SyntheticConfig, SyntheticSource, build_crops
from hand_pose_estimator.preprocess import DetectorConfig

log = logging.getLogger("hand_pose_estimator.train")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--data",
        nargs="+",
        default=["synthetic"],
        metavar="SRC",
        help="'synthetic' (MuJoCo depth renders of the synthetic operator, default) or "
        "'folder PATH' (labels.txt + intrinsics.yaml + 16-bit PNGs, see hand_pose_estimator.datasets)",
    )
    p.add_argument("--samples", type=int, default=24000, help="synthetic training frames (default 24000)")
    p.add_argument("--val-samples", type=int, default=500, help="synthetic validation frames (another seed)")
    p.add_argument(
        "--test-samples",
        type=int,
        default=1000,
        help="synthetic held-out test frames (another seed: unseen hand shapes), evaluated end-to-end",
    )
    p.add_argument("--frames-per-shape", type=int, default=40, help="synthetic frames rendered per random hand shape")
    p.add_argument(
        "--joint-order",
        choices=["mano", "bighand"],
        default="mano",
        help="joint order of a folder dataset's labels (bighand: reordered to MANO)",
    )
    p.add_argument("--flip-y", action="store_true", help="folder labels have y up: flip to the optical frame's y down")
    p.add_argument("--val-fraction", type=float, default=0.1, help="held-out fraction of a folder dataset")
    p.add_argument("--epochs", type=int, default=12, help="training epochs")
    p.add_argument("--batch", type=int, default=64, help="batch size")
    p.add_argument("--lr", type=float, default=1e-3, help="peak learning rate (Adam, cosine decay)")
    p.add_argument("--weight-decay", type=float, default=1e-5, help="Adam weight decay")
    p.add_argument("--seed", type=int, default=0, help="seeds the data, the initialisation and the batch order")
    p.add_argument("--device", choices=["cpu", "cuda"], default="cpu", help="training device")
    p.add_argument(
        "--threads",
        type=int,
        default=2,
        help="torch CPU threads (and the data workers' default); on a machine busy with other jobs "
        "1 can be several times faster than 2 (a preempted OpenMP thread stalls the other)",
    )
    p.add_argument("--workers", type=int, default=None, help="data generation processes (default --threads)")
    p.add_argument("--size", type=int, default=96, help="crop size in pixels (multiple of 16)")
    p.add_argument("--cube-mm", type=float, default=250.0, help="edge of the metric crop cube (mm)")
    p.add_argument(
        "--refine-prob",
        type=float,
        default=0.5,
        help="fraction of training crops centred like the estimator's second pass (0 = no second pass)",
    )
    p.add_argument("--out", default="hpe.pt", help="checkpoint to write (the JSON report goes beside it)")
    p.add_argument(
        "--cache",
        default=None,
        metavar="DIR",
        help="cache the preprocessed crops here (reused when the data settings match)",
    )
    p.add_argument("--val-every", type=int, default=1, help="validate (and save) every N epochs")
    p.add_argument(
        "--resume",
        default=None,
        metavar="CKPT",
        help="start from this checkpoint's weights (fine-tune); its crop size and cube are kept",
    )
    p.add_argument(
        "--time-limit",
        type=float,
        default=None,
        metavar="MIN",
        help="stop training after this many minutes (the LR schedule anneals within it)",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")


# --------------------------------------------------------------------------------------------------
def evaluate(estimator, source, progress: bool = True, desc: str = "test") -> tuple[dict, dict]:
    """End-to-end accuracy (``summarize``) and timing of ``estimator`` on a frame source."""
    errs, pre, net, tot = [], [], [], []
    n = 0
    for _, fr in tqdm(
        source.iter_frames(), total=len(source), desc=desc, disable=not progress, unit="frame", dynamic_ncols=True
    ):
        n += 1
        t = time.perf_counter()
        p = estimator.predict_full(fr.depth_mm, fr.intrinsics)
        tot.append((time.perf_counter() - t) * 1e3)
        if p is None:
            continue
        pre.append(p.preprocess_ms)
        net.append(p.network_ms)
        errs.append(joint_errors(p.joints, fr.joints))
    timing = {
        "total_ms_mean": float(np.mean(tot)) if tot else float("nan"),
        "total_ms_p95": float(np.percentile(tot, 95)) if tot else float("nan"),
        "preprocess_ms_mean": float(np.mean(pre)) if pre else float("nan"),
        "network_ms_mean": float(np.mean(net)) if net else float("nan"),
    }
    return summarize(np.array(errs).reshape(-1, 21), n), timing


def _key(d: dict) -> str:
    return hashlib.sha1(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]


def _crops(source, a, name: str, refine_prob: float, seed: int):
    desc = {
        "source": source.describe(),
        "cube_mm": a.cube_mm,
        "size": a.size,
        "refine_prob": refine_prob,
        "seed": seed,
        "version": 1,
    }
    path = Path(a.cache) / f"{name}_{_key(desc)}.npz" if a.cache else None
    if path is not None and path.is_file():
        cs = CropSet.load(path)
        log.info(f"{name}: {len(cs)} crops from the cache {path}")
        return cs, 0.0
    t = time.perf_counter()
    cs = build_crops(
        source,
        a.cube_mm,
        a.size,
        workers=a.workers or a.threads,
        progress=not a.no_progress,
        desc=name,
        refine_prob=refine_prob,
        seed=seed,
    )
    dt = time.perf_counter() - t
    log.info(f"{name}: {len(cs)} crops of {len(source)} frames ({cs.meta['detected']} detected) in {dt:.0f} s")
    if path is not None:
        cs.save(path)
    return cs, dt


def _sources(a):
    kind = a.data[0]
    if kind == "synthetic" and len(a.data) == 1:
        base = dict(frames_per_shape=a.frames_per_shape)
        train = SyntheticSource(SyntheticConfig(samples=a.samples, seed=a.seed, **base))
        val = SyntheticSource(SyntheticConfig(samples=a.val_samples, seed=a.seed + 100_001, **base))
        test = SyntheticSource(SyntheticConfig(samples=a.test_samples, seed=a.seed + 200_002, **base))
        return train, val, test
    if kind == "folder" and len(a.data) == 2:
        src = FolderSource(a.data[1], a.joint_order, a.flip_y)
        if len(src) < 2:
            raise ValueError(f"{a.data[1]}: need at least 2 labelled frames, got {len(src)}")
        perm = np.random.default_rng(a.seed).permutation(len(src))
        nv = min(max(1, int(round(len(src) * a.val_fraction))), len(src) - 1)
        val = Subset(src, np.sort(perm[:nv]))
        return Subset(src, np.sort(perm[nv:])), val, val
    raise ValueError(f"--data must be 'synthetic' or 'folder PATH', got {' '.join(a.data)!r}")


def cmd_train_hpe(a: argparse.Namespace) -> int:
    # heavy optional: torch (seconds to import); the estimator and the network import it at their top
    import torch

    # heavy optional: torch (above)
    from hand_pose_estimator.estimator import HandPoseEstimator, load_checkpoint, save_checkpoint
    from hand_pose_estimator.network import HandPoseNet, count_parameters  # heavy optional: torch (above)

    logging.basicConfig(level=logging.INFO, format="[%(levelname)s] %(name)s: %(message)s", stream=sys.stderr)
    log.setLevel(logging.INFO)
    for k in ("epochs", "batch", "val_every", "threads"):
        if getattr(a, k) < 1:
            raise ValueError(f"--{k.replace('_', '-')} must be >= 1, got {getattr(a, k)}")
    if not a.lr > 0:
        raise ValueError(f"--lr must be > 0, got {a.lr}")
    if a.device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device (or this torch is a CPU build)")
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    np.random.seed(a.seed)
    t_start = time.perf_counter()
    words = getattr(a, "command_line", None)  # hand-retarget's whole command line; else train.main's arguments
    command = "hand-retarget " + shlex.join(words) if words else "hand-retarget train-hpe " + shlex.join(a.argv)

    init = None
    if a.resume:
        init, pre, _ = load_checkpoint(a.resume)
        a.size, a.cube_mm = int(pre["size"]), float(pre["cube_mm"])
        log.info(f"resuming from {a.resume} (crop {a.size} px, cube {a.cube_mm:g} mm)")

    train_src, val_src, test_src = _sources(a)
    train, dt_train = _crops(train_src, a, "train", a.refine_prob, a.seed)
    val, dt_val = _crops(val_src, a, "val", a.refine_prob, a.seed + 1)
    if len(train) == 0:
        raise ValueError("no training frames with a detected hand")
    data_s = dt_train + dt_val

    device = torch.device(a.device)
    model = init if init is not None else HandPoseNet({"size": a.size})
    if init is None:
        model.init_prior(train.targets)
    model.to(device)
    log.info(
        f"HandPoseNet: {count_parameters(model) / 1e6:.2f} M parameters, input {a.size}x{a.size}, "
        f"{len(train)} training crops, {len(val)} validation crops"
    )
    opt = torch.optim.Adam(model.parameters(), lr=a.lr, weight_decay=a.weight_decay)
    loss_fn = torch.nn.SmoothL1Loss(beta=0.02)
    x_all = torch.from_numpy(np.ascontiguousarray(train.images))
    y_all = torch.from_numpy(np.ascontiguousarray(train.targets, np.float32))
    gen = torch.Generator().manual_seed(a.seed)
    steps_per_epoch = math.ceil(len(train) / a.batch)
    total = steps_per_epoch * a.epochs
    limit_s = a.time_limit * 60.0 if a.time_limit else None
    pre = {"cube_mm": a.cube_mm, "size": a.size, "detector": DetectorConfig().to_dict(), "refine": a.refine_prob > 0}
    history = []
    out = Path(a.out)
    t_train = time.perf_counter()
    step, stopped = 0, False

    def validate() -> float:
        model.eval()
        preds = []
        with torch.inference_mode():
            for i in range(0, len(val), 256):
                xb = torch.from_numpy(val.images[i : i + 256].astype(np.float32))[:, None].to(device)
                preds.append(model(xb).cpu().numpy())
        model.train()
        if not preds:
            return float("nan")
        p = np.concatenate(preds) * (val.cube / 2) + val.centers[:, None, :]
        return float(joint_errors(p, val.joints).mean())

    def progress_frac() -> float:
        f = step / total
        if limit_s:
            f = max(f, (time.perf_counter() - t_train) / limit_s)
        return min(f, 1.0)

    model.train()
    for epoch in range(1, a.epochs + 1):
        perm = torch.randperm(len(train), generator=gen)
        bar = tqdm(
            range(steps_per_epoch),
            desc=f"epoch {epoch}/{a.epochs}",
            disable=a.no_progress,
            dynamic_ncols=True,
            leave=False,
        )
        run_loss = 0.0
        for b in bar:
            idx = perm[b * a.batch : (b + 1) * a.batch]
            xb = x_all[idx].float()[:, None].to(device, non_blocking=True)
            yb = y_all[idx].to(device, non_blocking=True)
            lr = a.lr * (0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * progress_frac())))
            for g in opt.param_groups:
                g["lr"] = lr
            loss = loss_fn(model(xb), yb)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            lv = loss.item()
            run_loss = 0.98 * run_loss + 0.02 * lv if b else lv
            bar.set_postfix(loss=f"{run_loss:.4f}", lr=f"{lr:.1e}")
            if limit_s and time.perf_counter() - t_train > limit_s:
                stopped = True
                break
        bar.close()
        if epoch % a.val_every == 0 or epoch == a.epochs or stopped:
            err = validate()
            history.append(
                {
                    "epoch": epoch,
                    "step": step,
                    "val_mean_mm": err,
                    "loss": run_loss,
                    "elapsed_s": time.perf_counter() - t_train,
                }
            )
            log.info(
                f"epoch {epoch}: loss {run_loss:.4f}, validation mean joint error {err:.2f} mm "
                f"({time.perf_counter() - t_train:.0f} s)"
            )
            save_checkpoint(out, model.cpu(), pre, {"epoch": epoch, "seed": a.seed})
            model.to(device)
        if stopped:
            log.info(f"--time-limit reached after {step} of {total} steps (epoch {epoch})")
            break
    train_s = time.perf_counter() - t_train

    info = {
        "command": command,
        "seed": a.seed,
        "data": {
            "source": train_src.describe(),
            "train_frames": len(train_src),
            "train_crops": len(train),
            "val_frames": len(val_src),
            "val_crops": len(val),
            "test_frames": len(test_src),
            "refine_prob": a.refine_prob,
            "crop_size": a.size,
            "cube_mm": a.cube_mm,
        },
        "model": {
            "class": "HandPoseNet",
            "parameters": count_parameters(model),
            "config": model.config,
            "resumed_from": a.resume,
        },
        "training": {
            "epochs_run": history[-1]["epoch"] if history else 0,
            "steps": step,
            "batch": a.batch,
            "lr": a.lr,
            "device": a.device,
            "threads": a.threads,
            "stopped_by_time_limit": stopped,
            "history": history,
        },
        "wall_time_s": {"data": data_s, "train": train_s},
    }
    save_checkpoint(
        out, model.cpu(), pre, {"epoch": info["training"]["epochs_run"], "seed": a.seed, "command": command}
    )
    est = HandPoseEstimator(out, threads=a.threads)
    t = time.perf_counter()
    acc, timing = evaluate(est, test_src, progress=not a.no_progress)
    info["wall_time_s"]["test"] = time.perf_counter() - t
    info["wall_time_s"]["total"] = time.perf_counter() - t_start
    info["accuracy"] = {"test_set": f"held out: {test_src.describe()}", **acc}
    info["timing_during_test"] = {**timing, "threads": a.threads}
    info["checkpoint_bytes"] = out.stat().st_size
    js = out.with_suffix(".json")
    js.write_text(json.dumps(info, indent=1) + "\n")
    log.info(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB) and {js}")
    print(
        f"held-out test: mean {acc.get('mean_mm', float('nan')):.2f} mm, max<20 mm "
        f"{acc.get('frac_max_below_20mm', 0):.3f}, max<40 mm {acc.get('frac_max_below_40mm', 0):.3f}, "
        f"detected {acc['detected']}/{acc['frames']} | training {train_s / 60:.1f} min, data {data_s / 60:.1f} min"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hand-retarget train-hpe", description=__doc__.split("\n\n")[0])
    add_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    a = build_parser().parse_args(argv)
    a.argv = argv
    try:
        return cmd_train_hpe(a)
    except (ValueError, FileNotFoundError) as e:
        print(f"hand-retarget train-hpe: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
