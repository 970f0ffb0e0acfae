"""Command line: `python -m radar_slam_train mask|keypoints --data <dataset>... --out model.onnx`."""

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
    k = sub.add_parser("keypoints", help="train a keypoint network (Under the Radar) and export it to ONNX")
    for p, d in ((m, {"max_gap": 4, "res": 0.4, "width": 251, "clip": 1.0}), (k, {"max_gap": 2, "res": 0.75, "width": 128, "clip": 0.0})):
        p.add_argument("--data", nargs="+", required=True, help="Oxford-layout dataset folders to train on")
        p.add_argument("--val", nargs="*", default=[], help="held-out datasets (default: the last 10%% of each --data)")
        p.add_argument("--out", required=True, help="ONNX file to write (checkpoints go to <out>.ckpt.npz)")
        p.add_argument("--checkpoint", help="checkpoint file (default <out>.ckpt.npz)")
        p.add_argument("--no-resume", action="store_true", help="start afresh even if a checkpoint exists")
        p.add_argument("--channels", default="8,16,32", help="U-Net widths per level (thesis: 8,16,32,64,128,256)")
        p.add_argument("--resolution", type=float, default=d["res"], help="m/px of the model's Cartesian grid")
        p.add_argument("--width", type=int, default=d["width"], help="grid width px")
        p.add_argument("--steps", type=int, default=300)
        p.add_argument("--batch", type=int, default=4)
        p.add_argument("--lr", type=float, default=1e-3)
        p.add_argument("--clip-grad-norm", type=float, default=d["clip"],
                       help="clip gradients to this global norm before Adam (0: off; masks: 1, keypoints: 0)")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--lr-schedule", choices=["constant", "cosine"], default="constant",
                       help="cosine: lr decays to 0 over --steps (resuming with other --steps changes the schedule)")
        p.add_argument("--keep-best", action="store_true",
                       help="export the parameters of the lowest validation loss (checked every --val-every steps), not the last")
        p.add_argument("--max-gap", type=int, default=d["max_gap"], help="pairs (k-s, k) for s = 1..max-gap")
        p.add_argument("--checkpoint-every", type=int, default=25)
        p.add_argument("--val-every", type=int, default=50)
        p.add_argument("--val-pairs", type=int, default=16)
        p.add_argument("--trained-on", default="", help="the model's trained_on line (default: pairs and dataset names)")
        p.add_argument("--input-gain", type=float, default=1.0,
                       help="first-layer weight scale at initialisation (20: unit-scale activations on power / 255)")
    k.add_argument("--cell", type=int, default=8, help="cell_px: one keypoint per cell x cell pixels")
    k.add_argument("--descriptor-dim", type=int, default=16, help="D, the descriptor length")
    k.add_argument("--alpha", type=float, default=10.0, help="loss |t - t_gt| + alpha |R R_gt^T - I|")
    k.add_argument("--temperature", type=float, default=0.01, help="descriptor softmax temperature")
    k.add_argument("--no-scores", action="store_true",
                   help="ablate the score head: every keypoint weighs 1 (UtR's without-scores ablation)")
    k.add_argument("--place-weight", type=float, default=0.0,
                   help="add this times a place loss (InfoNCE over the batch on the max-pooled embeddings; 0: off)")
    k.add_argument("--rotate-deg", type=float, default=180.0, help="rotation augmentation of the later scan, +-deg (0: none)")
    m.add_argument("--dual", action="store_true", help="dual input: the pair (earlier, later) together")
    m.add_argument("--supervision", choices=["pose", "labels"], default="pose",
                   help="pose: through the differentiable pose estimator (default); labels: BCE on the simulator's static labels")
    m.add_argument("--stem", type=int, default=1, help="run the U-Net on the input max-pooled stem x stem (faster)")
    m.add_argument("--gates", choices=["raw", "classical"], default="raw",
                   help="what the mask (of the power) multiplies: the power, or the classical k-strongest mask's image")
    m.add_argument("--k-strongest", type=int, default=40, help="k of the classical mask (--gates classical)")
    m.add_argument("--peak-window", type=int, default=0, help="the classical mask's peak_window_bins (--gates classical)")
    m.add_argument("--min-range", type=float, default=6.0, help="returns nearer than this (m) are zeroed, as the odometry does")
    m.add_argument("--cache-dir", default="", help="keep converted images here as float16 .npy (faster epochs)")
    r = sub.add_parser("reference", help="write a mask or keypoint model's reference output on real scans (for the Rust load test)")
    r.add_argument("model", help="the .onnx mask or keypoint model")
    r.add_argument("--scan", nargs="+", required=True, help="polar PNG(s): one per input channel")
    r.add_argument("--out", required=True, help="JSON file to write")
    r.add_argument("--stride", type=int, default=10)
    ev = sub.add_parser("evaluate", help="the experiment table: radar-slam odometry + eval per dataset and mask")
    ev.add_argument("--bin", default="target/debug/radar-slam", help="the radar-slam binary")
    ev.add_argument("--data", nargs="+", required=True, help="held-out datasets")
    ev.add_argument("--mask", nargs="+", default=["raw", "classical"], help="raw, classical or .onnx models")
    ev.add_argument("--method", choices=["dense", "keypoints"], default="dense",
                    help="keypoints: --mask is then the front end: classical, or .onnx keypoint models")
    ev.add_argument("--json", help="also write the rows as JSON here")
    args = parser.parse_args(argv)
    _threads()
    from .data import DataError
    from .train import MaskTrainConfig, train_mask

    if args.command == "evaluate":
        from .evaluate import evaluate

        try:
            print(evaluate(args.bin, args.data, args.mask, args.json, method=args.method))
        except RuntimeError as e:
            print(f"error: {e}", file=sys.stderr)
            return 1
        return 0
    if args.command == "reference":
        from .reference import write_reference

        ref = write_reference(args.model, args.scan, args.out, args.stride)
        what = f"mean mask {ref['mean']}" if "mean" in ref else f"{len(ref['keypoints'])} keypoints"
        print(f"wrote {args.out}: {what}", file=sys.stderr)
        return 0
    if args.command == "keypoints":
        from .keypoints import KeypointTrainConfig, train_keypoints

        cfg = KeypointTrainConfig(
            data=list(args.data),
            val=list(args.val),
            resolution_m=args.resolution,
            width_px=args.width,
            cell_px=args.cell,
            descriptor_dim=args.descriptor_dim,
            channels=tuple(int(c) for c in args.channels.split(",")),
            steps=args.steps,
            batch=args.batch,
            lr=args.lr,
            clip_grad_norm=args.clip_grad_norm,
            keep_best=args.keep_best,
            lr_schedule=args.lr_schedule,
            seed=args.seed,
            max_gap=args.max_gap,
            alpha=args.alpha,
            temperature=args.temperature,
            rotate_deg=args.rotate_deg,
            scores=not args.no_scores,
            place_weight=args.place_weight,
            input_gain=args.input_gain,
            checkpoint_every=args.checkpoint_every,
            val_every=args.val_every,
            val_pairs=args.val_pairs,
            trained_on=args.trained_on,
        )
        try:
            train_keypoints(cfg, args.out, args.checkpoint, resume=not args.no_resume)
        except (DataError, ValueError, OSError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 1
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
            clip_grad_norm=args.clip_grad_norm,
            keep_best=args.keep_best,
            lr_schedule=args.lr_schedule,
            seed=args.seed,
            max_gap=args.max_gap,
            checkpoint_every=args.checkpoint_every,
            val_every=args.val_every,
            val_pairs=args.val_pairs,
            cache_dir=args.cache_dir,
            trained_on=args.trained_on,
            gates=args.gates,
            stem=args.stem,
            input_gain=args.input_gain,
            k_strongest=args.k_strongest,
            peak_window_bins=args.peak_window,
            min_range_m=args.min_range,
        )
        try:
            train_mask(cfg, args.out, args.checkpoint, resume=not args.no_resume)
        except (DataError, ValueError, OSError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
