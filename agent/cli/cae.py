"""``deepbuilder cae``: the parser and commands of the case B state CAE (generate, train, eval, info, encode)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from agent.cli.common import Formatter


def add_parser(sub: Any) -> None:
    """``deepbuilder cae generate | train | eval | info | encode``: the state CAE of case B (``simulation.state``)."""

    def fail(exc: Exception, what: str) -> SystemExit:
        return SystemExit(f"deepbuilder cae {what}: {exc}")

    def generate(args: argparse.Namespace) -> int:
        from simulation.state import data

        try:
            recipe = data.Recipe(config={"material": args.material}, min_segments=args.min_segments,
                            max_segments=args.max_segments, augment_share=args.augment_share,
                            toolpath=not args.no_toolpath, noise_std=args.noise_mm / 1e3)
            m = data.generate(args.out, args.count, args.val_count, seed=args.seed, val_seed=args.val_seed,
                              recipe=recipe, workers=args.workers, shard_size=args.shard_size,
                              progress=not args.no_progress, overwrite=args.overwrite)
        except (ValueError, FileExistsError) as exc:
            raise fail(exc, "generate") from None
        print(json.dumps({"out": args.out, **{k: v["count"] for k, v in m["splits"].items()}, **m["timing"]}))
        return 0

    def train(args: argparse.Namespace) -> int:
        from simulation.state import train_cae

        try:
            cfg = train_cae.TrainConfig(
                data=args.data, run_dir=args.run_dir or f"runs/cae{args.latent}", latent=args.latent,
                steps=args.steps, batch_size=args.batch_size, optimizer=args.optimizer, lr=args.lr,
                momentum=args.momentum, checkpoint_every=args.checkpoint_every, eval_every=args.eval_every,
                log_every=args.log_every, val_count=args.val_count, threads=args.threads, seed=args.seed,
                train_limit=args.train_limit, minutes=args.minutes, progress=not args.no_progress, arch=args.arch,
                truncation_voxels=args.truncation_voxels, surface_weight=args.surface_weight, augment=args.augment,
                cpu_minutes=args.cpu_minutes)
            out = train_cae.train(cfg, resume=args.resume)
        except (ValueError, FileExistsError, FileNotFoundError) as exc:
            raise fail(exc, "train") from None
        print(json.dumps(out))
        return 0

    def evaluate(args: argparse.Namespace) -> int:
        from simulation.state.compare import run_eval

        try:
            from simulation.state.encoders import shipped_weights

            def pick(value: str, latent: int) -> Path | str | None:
                return shipped_weights(latent) if value == "shipped" else None if value == "none" else value

            weights = {"cae144": pick(args.weights144, 144), "cae256": pick(args.weights256, 256)}
            out = run_eval(args.data, args.out, weights=weights,
                           count=args.count, pictures=args.pictures, edge_voxels=args.edge_voxels,
                           threads=args.threads, progress=not args.no_progress)
        except ValueError as exc:
            raise fail(exc, "eval") from None
        print(out["table"])
        print(f"written: {args.out}/fig12.md, fig12.json" + (", fig12.png" if out["picture"] else ""))
        return 0

    def info(args: argparse.Namespace) -> int:
        from simulation.state.encoders import SHIPPED_WEIGHTS_DIR

        paths = [Path(w) for w in args.weights] or sorted(SHIPPED_WEIGHTS_DIR.glob("cae*.pt"))
        if not paths:
            raise SystemExit(f"deepbuilder cae info: no weights given and none shipped in {SHIPPED_WEIGHTS_DIR}")
        from simulation.state.cae import read_metadata

        try:
            out = {str(p): read_metadata(p).to_dict() for p in paths}
        except ValueError as exc:
            raise fail(exc, "info") from None
        print(json.dumps(out, indent=1))
        return 0

    def standardise(args: argparse.Namespace) -> int:
        if args.count < 2:
            raise fail(ValueError(f"expected --count >= 2 states, got {args.count}"), "standardise")
        from simulation.state.cae import load_weights, read_metadata, set_latent_stats
        from simulation.state.data import CAEDataset
        from simulation.state.train_cae import latent_stats

        try:
            meta = read_metadata(args.weights)
            ds = CAEDataset(args.data, args.split)
            model, _ = load_weights(args.weights, latent=meta.latent, grid_shape=ds.grid_shape,
                                    grid_bounds=ds.grid_bounds)  # refuses data on another grid
            mean, std = latent_stats(model, ds, count=args.count)
            n = min(args.count, len(ds))
            new = set_latent_stats(args.weights, mean, std, out=args.out,
                                   source=f"{n} clean {args.split} states of {Path(args.data).name}")
        except (ValueError, OSError) as exc:
            raise fail(exc, "standardise") from None
        print(json.dumps({"weights": str(args.out or args.weights), "states": n, "sha256": new.weights_sha256,
                          "mean_abs_mean": float(abs(mean).mean()), "std_min": float(std.min()),
                          "std_max": float(std.max())}))
        return 0

    def encode(args: argparse.Namespace) -> int:
        from simulation.state.compare import encode_file

        try:
            wire = encode_file(args.input, args.encoder, args.weights)
        except (ValueError, OSError) as exc:
            raise fail(exc, "encode") from None
        text = json.dumps(wire)
        if args.out:
            Path(args.out).write_text(text)
            print(f"{wire['encoder']}: {wire['shape'][0] if len(wire['shape']) == 1 else wire['shape']} values "
                  f"-> {args.out}")
        else:
            print(text)
        return 0

    from simulation.state.encoders import ENCODERS

    cae = sub.add_parser("cae", help="the case B state CAE: generate data, train, compare with CP (Fig. 12), "
                         "encode", formatter_class=Formatter,
                         description="The printing state's 64^3 SDF compressed by the paper's convolutional "
                         "autoencoder (simulation.state). Typical: cae generate, cae train, cae eval.")
    cs = cae.add_subparsers(dest="cae_cmd", required=True)

    g = cs.add_parser("generate", help="procedural printing states (blocks, printed segments, scaling / bending / "
                      "twisting) as float16 SDF shards with a manifest", formatter_class=Formatter)
    g.add_argument("--out", default="data/cae", help="the data folder (manifest.json, train/, val/)")
    g.add_argument("--count", type=int, default=2000, help="training states (512 KiB each)")
    g.add_argument("--val-count", type=int, default=100, help="validation states (unseen: another seed)")
    g.add_argument("--seed", type=int, default=0, help="seed of the training states (state i: seed, i)")
    g.add_argument("--val-seed", type=int, default=1_000_000, help="seed of the validation states")
    g.add_argument("--workers", type=int, default=2, help="worker processes (1: in this process)")
    g.add_argument("--shard-size", type=int, default=128, help="states per .npy shard")
    g.add_argument("--min-segments", type=int, default=0, help="fewest printed segments of a state")
    g.add_argument("--max-segments", type=int, default=30, help="most printed segments of a state")
    g.add_argument("--augment-share", type=float, default=0.75, help="share of states scaled, bent and twisted")
    g.add_argument("--material", choices=("rigid", "ninjaflex"), default="rigid", help="deformation preset of the "
                   "printed segments")
    g.add_argument("--noise-mm", type=float, default=1.5, help="noise on the training input (the loader draws it)")
    g.add_argument("--no-toolpath", action="store_true", help="skip the tool path check of printed segments")
    g.add_argument("--overwrite", action="store_true", help="write over an existing data folder's manifest")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.set_defaults(fn=generate)

    t = cs.add_parser("train", help="train the CAE (the paper's SGD, or Adam) with TensorBoard/CSV logs, "
                      "checkpoints and resume", formatter_class=Formatter)
    t.add_argument("--data", default="data/cae", help="a data folder from cae generate")
    t.add_argument("--run-dir", default=None, help="the run's folder (default: runs/cae<latent>)")
    t.add_argument("--latent", type=int, choices=(144, 256), default=144, help="bottleneck size")
    t.add_argument("--steps", type=int, default=2000, help="total steps of the run (a resume counts those before)")
    t.add_argument("--minutes", type=float, default=None, help="stop after this many minutes (then as at the end)")
    t.add_argument("--batch-size", type=int, default=8, help="states per step")
    t.add_argument("--optimizer", choices=("sgd", "adam"), default="sgd", help="sgd: the paper's (momentum 0.7, "
                   "lr 0.02, no weight decay); adam: lr 1e-3")
    t.add_argument("--lr", type=float, default=None, help="learning rate (default: 0.02 for sgd, 1e-3 for adam)")
    t.add_argument("--momentum", type=float, default=0.7, help="SGD momentum")
    t.add_argument("--checkpoint-every", type=int, default=500, help="steps between checkpoints")
    t.add_argument("--eval-every", type=int, default=250, help="steps between validations")
    t.add_argument("--log-every", type=int, default=10, help="steps per train.csv row")
    t.add_argument("--val-count", type=int, default=None, help="validation states per evaluation (default: all)")
    t.add_argument("--train-limit", type=int, default=None, help="use the first N training states only")
    t.add_argument("--threads", type=int, default=1, help="torch threads")
    t.add_argument("--seed", type=int, default=0, help="seeds the weights, the batch order and the noise")
    t.add_argument("--arch", choices=("paper", "strided"), default="paper", help="paper: the paper's CAE; strided: "
                   "4 stride-2 convolutions of kernel 3, a fifth of the encoder's cost")
    t.add_argument("--truncation-voxels", type=float, default=None, help="clamp the SDF to this many voxels (input "
                   "and target; default: the whole SDF)")
    t.add_argument("--surface-weight", type=float, default=0.0, help="extra loss weight near the surface (0: MSE)")
    t.add_argument("--augment", action="store_true", help="random 90 degree turns about z and mirrors")
    t.add_argument("--cpu-minutes", type=float, default=None, help="stop after this many minutes of CPU time")
    t.add_argument("--resume", action="store_true", help="continue the run in --run-dir from its checkpoint")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(fn=train)

    e = cs.add_parser("eval", help="Fig. 12: CAE-144, CAE-256, CP-1, CP-4, CP-12 on unseen states (table, PNG)",
                      formatter_class=Formatter)
    e.add_argument("--data", default="data/cae", help="a data folder (its validation split is used)")
    e.add_argument("--weights144", default="shipped", help="CAE-144 weights file; shipped: the project's "
                   "(simulation/state/weights), none: skip the row")
    e.add_argument("--weights256", default="shipped", help="CAE-256 weights file; shipped: the project's "
                   "(simulation/state/weights), none: skip the row")
    e.add_argument("--count", type=int, default=50, help="validation states")
    e.add_argument("--out", default="runs/cae-eval", help="folder for fig12.md, fig12.json, fig12.png")
    e.add_argument("--pictures", type=int, default=2, help="states in the picture (0: no picture)")
    e.add_argument("--edge-voxels", type=float, default=1.5, help="surface triangle edge in voxels (picture)")
    e.add_argument("--threads", type=int, default=1, help="torch threads of the CAE")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(fn=evaluate)

    i = cs.add_parser("info", help="what a weights file holds: latent, grid, data recipe, seed, metrics, sha256 "
                      "(checked)", formatter_class=Formatter)
    i.add_argument("weights", nargs="*", help="weights files (default: the shipped ones, simulation/state/weights)")
    i.set_defaults(fn=info)

    st = cs.add_parser("standardise", help="measure a weights file's latent (mean and std per unit) on data states "
                       "and write them into its metadata, so that the cae encoder gives the latent standardised",
                       formatter_class=Formatter)
    st.add_argument("weights", help="the weights file (rewritten in place unless --out; its sha256 stays)")
    st.add_argument("--data", required=True, help="a data folder of `deepbuilder cae generate` on the same grid")
    st.add_argument("--split", choices=("train", "val"), default="train", help="which states")
    st.add_argument("--count", type=int, default=1000, help="states to measure on, at most")
    st.add_argument("--out", default=None, help="write the file here instead")
    st.set_defaults(fn=standardise)

    n = cs.add_parser("encode", help="a state mesh file (STL, OBJ, PLY, GLB: scene frame, metres) or an SDF .npy "
                      "(64^3) -> the encoding as JSON", formatter_class=Formatter)
    n.add_argument("input", help="mesh file or .npy SDF on the scene's play volume grid")
    n.add_argument("--encoder", choices=ENCODERS, default="cae144", help="the encoding")
    n.add_argument("--weights", default=None, help="weights file of a cae encoder (default: the shipped one)")
    n.add_argument("--out", default=None, help="JSON file to write (default: print it)")
    n.set_defaults(fn=encode)
