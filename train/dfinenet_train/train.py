"""Training CLI: ``python -m dfinenet_train.train --data SEQ [SEQ ...] --out RUN``.

Adam (lr 1e-4, β (0.9, 0.999), weight decay 3e-4) and batch 8 as the paper; the sparse input
is corrupted on the fly (``--sensor``, default a mix around the paper protocol). Resumable:
``RUN/last.pt`` holds weights, optimiser, step and sampler state and is rewritten every
``--checkpoint-every`` steps and at the end; ``--resume`` continues from it. Every step's losses
go to ``RUN/losses.csv``; a progress bar shows the running loss.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import pickle
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch
from tqdm import tqdm

from .data import PairSampler, TumSequence, load_sequence
from .losses import TERMS, WEIGHTS
from .model import DFineNet
from .nets import RESOLUTIONS
from .onnx_init import load_onnx_weights

log = logging.getLogger("dfinenet_train")


def make_optimizer(model: torch.nn.Module, lr: float = 1e-4) -> torch.optim.Optimizer:
    return torch.optim.Adam(model.parameters(), lr=lr, betas=(0.9, 0.999), weight_decay=3e-4)


def save_checkpoint(path: Path, model: DFineNet, opt, step: int, sampler_rng: bytes, args: dict, elapsed_s: float) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save(
        {
            "model": model.state_dict(),
            "optimizer": opt.state_dict(),
            "step": step,
            "sampler_rng": sampler_rng,  # the state that draws step + 1's batch
            "config": model.config,
            "depth_size": model.depth_size,
            "pose_size": model.pose_size,
            "input_scale": model.input_scale,
            "args": args,
            "elapsed_s": elapsed_s,
        },
        tmp,
    )
    tmp.replace(path)  # a crash mid-write never leaves a half checkpoint


def load_model(path: str | Path) -> tuple[DFineNet, dict]:
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    model = DFineNet(ckpt["config"], ckpt["input_scale"], ckpt["depth_size"], ckpt["pose_size"])
    model.load_state_dict(ckpt["model"])
    return model, ckpt


def load_averaged_model(paths: list[str | Path]) -> tuple[DFineNet, dict]:
    """The model of several checkpoints of one run with their weights averaged (stochastic
    weight averaging, Izmailov et al. 2018): with a constant learning rate the weights wander
    around a minimum from checkpoint to checkpoint, and their mean lies nearer its centre.
    Integer buffers (BatchNorm's batch count) come from the last; its dict is returned."""
    model, ckpt = load_model(paths[-1])
    if len(paths) == 1:
        return model, ckpt
    states = [torch.load(p, map_location="cpu", weights_only=False)["model"] for p in paths[:-1]] + [ckpt["model"]]
    mean = {k: torch.stack([s[k] for s in states]).mean(0) if v.is_floating_point() else v for k, v in states[-1].items()}
    model.load_state_dict(mean)
    return model, ckpt


def init_weights(model: DFineNet, state: dict) -> str:
    """Loads `state` into `model`; a weight whose input-channel count grew (a stem given a new
    input channel) keeps the old channels and starts the new ones at zero, so the net's
    output is unchanged. Returns a summary."""
    own = model.state_dict()
    widened = []
    for k, v in state.items():
        if k in own and own[k].shape != v.shape and own[k].dim() == 4 and own[k].shape[0] == v.shape[0] and own[k].shape[1] > v.shape[1]:
            w = torch.zeros_like(own[k])
            w[:, : v.shape[1]] = v
            state[k] = w
            widened.append(k)
    model.load_state_dict(state)
    return f"widened {', '.join(widened)}" if widened else "all weights as they were"


def group_weights(sim: list, real: list, real_share: float) -> list[float]:
    """Per-sequence draw weights: `real_share` of the pairs from the real sequences, the rest
    from the others, each group in proportion to its sequences' frame counts."""
    if not real or not sim:
        return [1.0] * (len(sim) + len(real))
    n_sim, n_real = sum(len(s.rgb) for s in sim), sum(len(s.rgb) for s in real)
    return [(1.0 - real_share) * len(s.rgb) / n_sim for s in sim] + [real_share * len(s.rgb) / n_real for s in real]


def train(args: argparse.Namespace) -> dict:
    torch.manual_seed(args.seed)
    if args.threads:
        torch.set_num_threads(args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = DFineNet(args.config, args.input_scale, args.depth_size, args.pose_size)
    model.loss_weights.update(args.loss_weight or {})
    log.info("loss weights: %s", ", ".join(f"{k} {v:g}" for k, v in model.loss_weights.items()))
    h, w = model.depth_size
    sim = [load_sequence(TumSequence.open(p), h, w) for p in args.data]
    real = [load_sequence(TumSequence.open(p), h, w) for p in args.real]
    log.info("loaded %d + %d real sequences, %d + %d frames at %dx%d", len(sim), len(real), sum(len(s.rgb) for s in sim), sum(len(s.rgb) for s in real), w, h)
    sampler = PairSampler(sim + real, args.sensor, args.seed, weights=group_weights(sim, real, args.real_share))
    opt = make_optimizer(model, args.lr)
    step, elapsed = 0, 0.0
    ckpt_path = out / "last.pt"
    if args.init and not (args.resume and ckpt_path.exists()):
        # fine-tuning: weights from another run, fresh optimiser and step count
        copied = init_weights(model, torch.load(args.init, map_location="cpu", weights_only=False)["model"])
        log.info("initialised from %s (%s)", args.init, copied)
    if args.init_onnx:
        # weights of an exported model; its BatchNorms were folded, so they stay frozen
        # (onnx_init says why), also when this run is resumed
        model.freeze_batchnorm()
        if not (args.resume and ckpt_path.exists()):
            log.info("initialised from %s (%s)", args.init_onnx, load_onnx_weights(model, args.init_onnx))
    if args.resume and ckpt_path.exists():
        ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        step, elapsed = ckpt["step"], ckpt.get("elapsed_s", 0.0)
        sampler.rng.bit_generator.state = pickle.loads(ckpt["sampler_rng"])
        log.info("resumed from %s at step %d", ckpt_path, step)
    loss_file = (out / "losses.csv").open("a", newline="")
    writer = csv.writer(loss_file)
    if step == 0:
        writer.writerow(["step", "loss", *TERMS, "seconds"])
    model.train()
    history = []
    t0 = time.perf_counter()
    bar = tqdm(range(step, args.steps), initial=step, total=args.steps, desc="train", disable=args.quiet)
    # the next batch is drawn on a thread while this one trains (numpy and PIL release the GIL)
    prefetch = ThreadPoolExecutor(1)
    rng_state = pickle.dumps(sampler.rng.bit_generator.state)
    upcoming = prefetch.submit(sampler.batch, args.batch)
    for step in bar:
        batch = upcoming.result()
        rng_state = pickle.dumps(sampler.rng.bit_generator.state)
        upcoming = prefetch.submit(sampler.batch, args.batch)
        loss, terms, _, _ = model(batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        now = elapsed + time.perf_counter() - t0
        writer.writerow([step + 1, f"{float(loss.detach()):.6f}", *(f"{terms[k]:.6f}" for k in TERMS), f"{now:.1f}"])
        history.append(float(loss.detach()))
        bar.set_postfix(loss=f"{float(loss.detach()):.4f}", sup=f"{terms['supervised']:.4f}", pho=f"{terms['photometric']:.4f}")
        if (step + 1) % args.checkpoint_every == 0:
            loss_file.flush()
            save_checkpoint(ckpt_path, model, opt, step + 1, rng_state, vars(args), now)
        if args.keep_every and (step + 1) % args.keep_every == 0:
            save_checkpoint(out / f"step_{step + 1}.pt", model, opt, step + 1, rng_state, vars(args), now)
    prefetch.shutdown(cancel_futures=True)
    loss_file.close()
    total = elapsed + time.perf_counter() - t0
    save_checkpoint(ckpt_path, model, opt, args.steps, rng_state, vars(args), total)
    summary = {"steps": args.steps, "seconds": total, "first_losses": history[:5], "last_losses": history[-5:]}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def loss_weight(s: str) -> tuple[str, float]:
    """NAME=VALUE, NAME one of the loss terms (losses.WEIGHTS)."""
    name, sep, value = s.partition("=")
    if not sep or name not in WEIGHTS:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE with NAME one of {', '.join(WEIGHTS)}, got {s!r}")
    try:
        w = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r}: {value!r} is not a number") from None
    if not (w >= 0.0 and w < float("inf")):
        raise argparse.ArgumentTypeError(f"{s!r}: a loss weight is a finite number ≥ 0")
    return name, w


def size(s: str) -> tuple[int, int]:
    h, w = s.lower().split("x")
    return int(h), int(w)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m dfinenet_train.train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", nargs="+", required=True, help="TUM-layout sequence folders")
    ap.add_argument("--real", nargs="*", default=[], help="real TUM-layout sequences (sampled apart, see --real-share)")
    ap.add_argument("--real-share", type=float, default=0.4, help="fraction of training pairs drawn from --real")
    ap.add_argument("--out", required=True, help="run folder (checkpoints, losses.csv)")
    ap.add_argument("--config", default="realtime", choices=list(RESOLUTIONS))
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--sensor", default="mix", help="one of dfinenet_train.sensors.NAMES (default mix)")
    ap.add_argument("--input-scale", type=float, default=1.0 / 15.0, help="sparse input = metres × this (paper: 1/15 indoor)")
    ap.add_argument("--depth-size", type=size, default=None, help="HxW of the depth net (config default)")
    ap.add_argument("--pose-size", type=size, default=None, help="hxw of the pose net (config default)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--checkpoint-every", type=int, default=100)
    ap.add_argument("--keep-every", type=int, default=0, help="also keep a copy of the checkpoint every this many steps (step_N.pt), to choose one afterwards")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--init", default=None, help="start from this checkpoint's weights (fine-tuning)")
    ap.add_argument("--init-onnx", default=None, help="start from an exported model folder (depth.onnx, pose.onnx); BatchNorm frozen")
    ap.add_argument("--loss-weight", type=loss_weight, action="append", metavar="NAME=VALUE", help="a loss term's weight instead of losses.WEIGHTS' (repeatable)")
    ap.add_argument("--quiet", action="store_true")
    return ap


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    summary = train(parser().parse_args(argv))
    log.info("done: %s", json.dumps(summary))


if __name__ == "__main__":
    main()
