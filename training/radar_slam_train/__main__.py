"""Command line: `python -m radar_slam_train mask --data <dataset>... --out model.onnx`."""

from __future__ import annotations

import argparse
import os
import sys


def _threads():
    # share the CPU politely unless the caller chose otherwise
    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m radar_slam_train", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    m = sub.add_parser("mask", help="train a mask network and export it to ONNX")
    m.add_argument("--data", nargs="+", required=True, help="Oxford-layout dataset folders to train on")
    m.add_argument("--val", nargs="*", default=[], help="held-out datasets (default: the last 10%% of each --data)")
    m.add_argument("--out", required=True, help="ONNX file to write (checkpoints go to <out>.ckpt.npz)")
    m.add_argument("--checkpoint", help="checkpoint file (default <out>.ckpt.npz)")
    m.add_argument("--no-resume", action="store_true", help="start afresh even if a checkpoint exists")
    m.add_argument("--dual", action="store_true", help="dual input: the pair (earlier, later) together")
    m.add_argument("--supervision", choices=["pose", "labels"], default="pose",
                   help="pose: through the differentiable pose estimator (default); labels: BCE on the simulator's static labels")
    m.add_argument("--channels", default="8,16,32", help="U-Net widths per level (thesis: 8,16,32,64,128,256)")
    m.add_argument("--resolution", type=float, default=0.4, help="m/px (the odometry's resolution_m)")
    m.add_argument("--width", type=int, default=251, help="grid width px (the odometry's: 2 round(half_extent/res) + 1)")
    m.add_argument("--steps", type=int, default=300)
    m.add_argument("--batch", type=int, default=4)
    m.add_argument("--lr", type=float, default=1e-3)
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--max-gap", type=int, default=4, help="pairs (k-s, k) for s = 1..max-gap")
    m.add_argument("--checkpoint-every", type=int, default=25)
    m.add_argument("--val-every", type=int, default=50)
    m.add_argument("--val-pairs", type=int, default=16)
    m.add_argument("--trained-on", default="", help="the model's trained_on line (default: pairs and dataset names)")
    m.add_argument("--cache-dir", default="", help="keep converted images here as float16 .npy (faster epochs)")
    r = sub.add_parser("reference", help="write a mask model's reference output on real scans (for the Rust load test)")
    r.add_argument("model", help="the .onnx mask model")
    r.add_argument("--scan", nargs="+", required=True, help="polar PNG(s): one per input channel")
    r.add_argument("--out", required=True, help="JSON file to write")
    r.add_argument("--stride", type=int, default=10)
    ev = sub.add_parser("evaluate", help="the experiment table: radar-slam odometry + eval per dataset and mask")
    ev.add_argument("--bin", default="target/debug/radar-slam", help="the radar-slam binary")
    ev.add_argument("--data", nargs="+", required=True, help="held-out datasets")
    ev.add_argument("--mask", nargs="+", default=["raw", "classical"], help="raw, classical or .onnx models")
    ev.add_argument("--json", help="also write the rows as JSON here")
    args = parser.parse_args(argv)
    _threads()
    from .data import DataError
    from .train import MaskTrainConfig, train_mask

    if args.command == "evaluate":
        from .evaluate import evaluate

        try:
            print(evaluate(args.bin, args.data, args.mask, args.json))
        except RuntimeError as e:
            print(f"error: {e}", file=sys.stderr)
            return 1
        return 0
    if args.command == "reference":
        from .reference import write_reference

        ref = write_reference(args.model, args.scan, args.out, args.stride)
        print(f"wrote {args.out}: mean mask {ref['mean']}", file=sys.stderr)
        return 0
    if args.command == "mask":
        cfg = MaskTrainConfig(
            data=list(args.data),
            val=list(args.val),
            resolution_m=args.resolution,
            width_px=args.width,
            dual=args.dual,
            channels=tuple(int(c) for c in args.channels.split(",")),
            supervision=args.supervision,
            steps=args.steps,
            batch=args.batch,
            lr=args.lr,
            seed=args.seed,
            max_gap=args.max_gap,
            checkpoint_every=args.checkpoint_every,
            val_every=args.val_every,
            val_pairs=args.val_pairs,
            cache_dir=args.cache_dir,
            trained_on=args.trained_on,
        )
        try:
            train_mask(cfg, args.out, args.checkpoint, resume=not args.no_resume)
        except (DataError, ValueError, OSError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
