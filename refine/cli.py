"""Command line: ``refine run | batch | metrics | convert | export | render | inspect | train-contacts | bench``.
A thin layer over the Python API."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import textwrap
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

from . import __version__
from .errors import InputError, RefineError

if TYPE_CHECKING:
    from .config import RunConfig

log = logging.getLogger("refine")

EPILOG = textwrap.dedent("""\
    examples:
      refine run data_samples/walk_noisy_world.npz --truth data_samples/walk_truth.npz -o out/walk
                                                  # refine, compare with the truth, write result.npz, metrics.json,
                                                  # report.html
      refine run mp.npz --skeleton mediapipe33 --fps 25 -o out/mp
                                                  # MediaPipe world landmarks (no names, no fps in the file)
      refine run take.c3d --contacts heuristic --stages contacts -o out/take
      refine metrics noisy.npz --truth truth.npz  # figures of a motion against ground truth
      refine convert take.bvh -o take.csv         # joints in metres, +Z up, canonical names
      refine export out/walk/result.npz --format opensim,bvh -o out/walk/export
                                                  # OpenSim .trc/_grf.mot/_grf.xml and a BVH of a result
      refine inspect take.c3d                     # what the loader reads and infers
      refine render out/walk/result.npz --compare data_samples/walk_noisy_world.npz -o out/walk/video.mp4
                                                  # input | refined side by side, contacts lit, GRF arrows
      refine bench --data ../shared/data -o out/bench  # BENCHMARKS.md + bench.json over the evaluation pack

    exit codes: 0 ok, 2 bad input (nothing written), 3 a stage failed (last good stage written and marked),
    1 internal error.
    """)


BATCH_EPILOG = textwrap.dedent("""\
    examples:
      refine batch takes/ -o out/ --jobs 2        # every readable file under takes/, 2 workers
      refine batch ../shared/data/forceplate_noisy -o out/fp --pattern '*__world.npz' \\
          --truth-dir ../shared/data/forceplate --timeout 300
                                                  # with accuracy figures; a file stuck 5 minutes is given up
      refine batch takes/ -o out/                 # again: completed files are skipped, failed ones redone
      refine batch takes/ -o out/ --force --stages contacts,kinematics --contacts heuristic
      refine batch /shared/takes -o /shared/out --engine ray --address HEAD:6379
                                                  # on a Ray cluster (same paths on every node; see README)
    """)


def _add_load_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("input interpretation (override what the file says or what is inferred)")
    g.add_argument("--skeleton", help="joint order/names of the file: mediapipe33, smpl24, h36m17, coco17, body25, "
                   "evalpack19 (needed when the file has no joint names)")
    g.add_argument("--fps", type=float, help="frames per second (needed when the file does not say)")
    g.add_argument("--up", help="which input axis points up: +x, -x, +y, -y, +z, -z (camera frames: -y)")
    g.add_argument("--units", help="input units: m, cm, mm, inch, cmu, or metres per unit (e.g. 0.001)")
    g.add_argument("--global-path", choices=("keep", "drop"),
                   help="the input's global path: keep it, or drop it and recover it from the foot contacts "
                        "(default: dropped only when the feet never stop, as with an estimator's depth drift; "
                        "pass drop for treadmill data in the lab frame)")
    g.add_argument("--intrinsics", type=_intrinsics_arg, metavar="FX,FY,CX,CY",
                   help="camera of the file's image keypoints, in pixels (or one focal length F: principal point at "
                        "the image centre). The joints are then taken to be that camera's coordinates (x right, y "
                        "down, z forward), and the kinematic fit also matches the keypoints. MediaPipe files "
                        "without intrinsics get an assumed camera (focal length the image diagonal); 'none': no "
                        "image term")


def _intrinsics_arg(text: str) -> tuple[float, ...]:
    if text.strip().lower() == "none":
        return ()
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FX,FY,CX,CY or F in pixels, got {text!r}") from None
    if len(values) not in (1, 4):
        raise argparse.ArgumentTypeError(f"expected 4 numbers (FX,FY,CX,CY) or 1 (F), got {len(values)}")
    return values


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mass", type=float, help="body mass in kg (default: the truth file's, else 70)")
    p.add_argument("--sex", choices=("male", "female"), help="de Leva segment table (default male)")
    p.add_argument("--stages", help="comma-separated stages after loading (default contacts,kinematics,dynamics)")
    p.add_argument("--contacts", choices=("model", "heuristic"),
                   help="contact labels: the learned model (default) or the height + speed rule baseline")
    p.add_argument("--config", type=Path, help="TOML file with RunConfig fields (flags override it)")


def _run_config(args: argparse.Namespace) -> RunConfig:
    """RunConfig from --config, then the load and run flags."""
    from .config import load_config

    stages = tuple(s.strip().lower() for s in args.stages.split(",") if s.strip()) if args.stages is not None else None
    return load_config(args.config, mass=args.mass, sex=args.sex, stages=stages,
                       load={"skeleton": args.skeleton, "fps": args.fps, "up": args.up, "units": args.units,
                             "global_path": args.global_path, "intrinsics": args.intrinsics},
                       contacts={"method": args.contacts})


def _add_verbosity(p: argparse.ArgumentParser) -> None:
    p.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors on stderr")
    p.add_argument("-v", "--verbose", action="store_true", help="debug output and tracebacks")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="refine", formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG,
        description="Physics-based refinement of 3D human motion: reads a pose sequence (npz, npy, json, csv, "
                    "bvh, c3d, trc; any common skeleton), fixes feet that float, sink and skate, and reports the "
                    "ground reaction forces the motion implies.")
    parser.add_argument("--version", action="version", version=f"refine {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("run", help="refine a motion and write result.npz, metrics.json, report.html",
                       description="Load INPUT, run the stages, write OUTDIR/result.npz, metrics.json and "
                                   "report.html. Progress goes to stderr.", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", type=Path, help="pose file")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR", help="output directory")
    _add_load_options(p)
    _add_run_options(p)
    p.add_argument("--truth", type=Path, help="ground truth npz (../shared/data schema) for accuracy figures")
    p.add_argument("--export", metavar="FORMATS", help="also export the result into OUTDIR, comma-separated: "
                   "opensim, bvh, csv, json (see 'refine export -h')")
    p.add_argument("--render", action="store_true", help="also write OUTDIR/video.mp4: input | refined side by side "
                   "(see 'refine render -h')")
    _add_verbosity(p)

    p = sub.add_parser("batch", help="refine every file of a folder tree in parallel, resumable; summary.json/csv",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=BATCH_EPILOG,
                       description=textwrap.dedent("""\
                           Refine every pose file under INPUT_DIR (recursively) into OUT_DIR, mirroring the
                           tree: INPUT_DIR/a/walk.npz -> OUT_DIR/a/walk/ (result.npz, metrics.json,
                           report.html, and done.json written last). Files run in parallel on --jobs worker
                           processes (or on Ray); a file that fails (unreadable, bad shapes, a failed stage, a
                           crashed or timed-out worker) is recorded and the others go on. OUT_DIR/summary.json
                           and summary.csv list every file: status (ok, failed, skipped), stage reached,
                           seconds, final-stage figures, and the error of a failure.
                           Resume: rerun the same command; a file whose done.json is newer than the file is
                           skipped, failed files are redone (--force redoes all).
                           Exit codes: 0 all ok or skipped, 1 some failed, 2 bad arguments."""))
    p.add_argument("input_dir", type=Path, metavar="INPUT_DIR", help="folder of pose files (searched recursively)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT_DIR", help="output folder")
    p.add_argument("-j", "--jobs", type=int, metavar="N", help="parallel workers (default: the CPUs available; "
                   "with --address, one per CPU of the cluster)")
    p.add_argument("--engine", choices=("local", "ray"), default="local",
                   help="local worker processes (default) or Ray (pip install 'refine[ray]')")
    p.add_argument("--address", metavar="ADDR", help="with --engine ray: join this running cluster (HEAD:6379) "
                   "instead of starting a local one")
    p.add_argument("--pattern", metavar="GLOB", help="only files matching GLOB at any depth, e.g. '*__world.npz' "
                   "(default: every file with a readable extension)")
    p.add_argument("--timeout", type=float, metavar="S", help="give up on a file after S seconds (its worker is "
                   "killed and replaced); default: no limit")
    p.add_argument("--force", action="store_true", help="redo files whose results are complete")
    p.add_argument("--truth-dir", type=Path, metavar="DIR", help="truth files for accuracy figures: for "
                   "<trial>__<frame>.npz DIR/<trial>.npz, for X_noisy_*.npz DIR/X_truth.npz, else DIR/<same name>")
    _add_load_options(p)
    _add_run_options(p)
    _add_verbosity(p)

    p = sub.add_parser("metrics", help="print the figures of a pose file or result.npz (-o: also as JSON)",
                       description="Compute DESIGN 3.4 figures for FILE: a pose file (evaluated as loaded) or a "
                                   "result.npz from 'refine run' (evaluated with its contacts, floor and forces).")
    p.add_argument("file", type=Path)
    p.add_argument("--truth", type=Path, help="ground truth npz, frame for frame")
    p.add_argument("-o", "--output", type=Path, help="also write the figures to this JSON file (default: print only)")
    p.add_argument("--mass", type=float, help="body mass in kg (default: the truth file's, else 70)")
    _add_load_options(p)
    _add_verbosity(p)

    p = sub.add_parser("convert", help="write a pose file's joints as npz, json, csv or bvh",
                       description="Load INPUT (any format) and write its canonical joints (metres, +Z up) "
                                   "to OUTPUT, chosen by extension: .npz .json .csv .bvh")
    p.add_argument("input", type=Path)
    p.add_argument("-o", "--output", type=Path, required=True)
    _add_load_options(p)
    _add_verbosity(p)

    p = sub.add_parser("export", help="write a result.npz for OpenSim, animation tools, or as CSV / JSON tables",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description=textwrap.dedent("""\
                           Write RESULT (a result.npz from 'refine run') in other tools' formats, into OUTDIR
                           as STEM.* with STEM the result file's name (result):
                             opensim  STEM.trc       refined joints as virtual markers (mm), for IK
                                      STEM_grf.mot   per foot: force (heel + toe), centre of pressure on the
                                                     floor, free moment; OpenSim's ground_force_v*/p* and
                                                     ground_torque_* columns (left foot: prefix 1_)
                                      STEM_grf.xml   ExternalLoads attaching them to calcn_r / calcn_l, for ID
                                      Frame: OpenSim's Y up, (x, y, z)_osim = (x, z, -y)_refine; s, m, N, N m.
                             bvh      STEM.bvh       a skeleton fitted to the joints (Blender, Maya; Y up, cm)
                             csv      STEM.csv       one row per frame: time, joints xyz, contacts 0/1 of
                             json     STEM.json      l_heel l_toe r_heel r_toe, their forces xyz, centre of
                                                     mass, local motion phases [0, 1) and amplitudes;
                                                     header: units (m, N, s), frame (+Z up) and floor"""),
                       epilog=textwrap.dedent("""\
                           examples:
                             refine export out/walk/result.npz --format opensim -o out/walk/opensim
                             refine export out/walk/result.npz --format bvh,csv,json -o out/walk/export
                             refine run walk.npz -o out/walk --export opensim,bvh   # run, then export"""))
    p.add_argument("result", type=Path, help="result.npz written by 'refine run'")
    p.add_argument("--format", required=True, metavar="FORMATS",
                   help="comma-separated: opensim, bvh, csv, json")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR", help="output directory")
    _add_verbosity(p)

    p = sub.add_parser("render", help="video of a result.npz: the body model, contacts lit, force arrows",
                       description="Render RESULT headless (MuJoCo, EGL) to an mp4 video: the body model posed on "
                                   "the motion over its floor, contact points lit green while in contact, ground "
                                   "reaction forces as arrows (0.6 m per body weight), camera following the body. "
                                   "With --compare, INPUT (a pose file, evaluated as loaded, or another "
                                   "result.npz) is shown on the left, RESULT on the right.")
    p.add_argument("result", type=Path, help="result.npz written by 'refine run'")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="VIDEO", help="mp4 file to write")
    p.add_argument("--compare", type=Path, metavar="INPUT", help="show this motion beside the result")
    p.add_argument("--size", type=_video_size, default=(640, 480), metavar="WxH",
                   help="video size in pixels, split between the panels (default 640x480)")
    p.add_argument("--fps", type=float, default=30.0, help="video frames per second (default 30)")
    p.add_argument("--png", type=Path, metavar="STRIP", help="also write a PNG strip of 6 key frames")
    g = p.add_argument_group("the --compare pose file, read as 'refine run' read it (its frame rate, when the "
                             "file does not say, is the result's)")
    g.add_argument("--skeleton", help="joint order/names of the file (e.g. mediapipe33; needed when it has no "
                                      "joint names)")
    g.add_argument("--up", help="which of its axes points up: +x, -x, +y, -y, +z, -z")
    g.add_argument("--units", help="its units: m, cm, mm, inch, cmu, or metres per unit")
    _add_verbosity(p)

    p = sub.add_parser("train-contacts", help="train the contact model from ../shared/data (minutes, deterministic)",
                       description="Train the foot-contact model on noisy versions (own generator, several seeds, "
                                   "world/cam/rootrel frames) of the force-plate and clean-mocap clips of DATA. "
                                   "With --evaluate, also score it held out (leave-one-trial-out on "
                                   "forceplate_noisy, and on the real MediaPipe clips) and write the model card.")
    p.add_argument("--data", type=Path, default=Path("../shared/data"), help="data tree (default ../shared/data)")
    p.add_argument("-o", "--output", type=Path, default=Path("models/contacts_v1.json"),
                   help="model file to write (default models/contacts_v1.json)")
    p.add_argument("--evaluate", action="store_true",
                   help="held-out evaluation and model card (about 10 minutes on 2 cores)")
    _add_verbosity(p)

    p = sub.add_parser("bench", help="benchmark suite over ../shared/data: BENCHMARKS.md and bench.json",
                       description="Run the pipeline over every group of DATA (forceplate, forceplate_noisy, "
                                   "mediapipe33, mocap_clean, dance1) with its truth, the heuristic contact baseline "
                                   "and a scaling series (a real trial tiled to each length, each in a fresh process); "
                                   "write OUTDIR/BENCHMARKS.md and OUTDIR/bench.json. Exit 3 if any stage failed.")
    p.add_argument("--data", type=Path, default=Path("../shared/data"), help="data tree (default ../shared/data)")
    p.add_argument("--quick", action="store_true", help="a small subset (2 forceplate_noisy files, 1 mediapipe33 "
                   "file, 5 s scaling) for CI: a few minutes; fails on a crashed stage, asserts nothing on timing")
    p.add_argument("--only", metavar="GROUP[,GROUP]", help="only these groups")
    p.add_argument("--no-scaling", action="store_true", help="skip the scaling series")
    p.add_argument("--scaling-lengths", metavar="S[,S]", help="scaling input lengths in seconds "
                   "(default 5,30,120,600; 5 with --quick)")
    p.add_argument("--config", type=Path, help="TOML file with RunConfig fields for every run")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR", help="output directory")
    _add_verbosity(p)

    p = sub.add_parser("inspect", help="show what the loader reads and infers from a pose file")
    p.add_argument("input", type=Path)
    _add_load_options(p)
    _add_verbosity(p)
    return parser


def _setup_logging(args: argparse.Namespace) -> None:
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("refine: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)


def _load(args: argparse.Namespace, path: Path):
    from .io import load

    return load(path, skeleton=args.skeleton, fps=args.fps, up=args.up, units=args.units,
                global_path=args.global_path, intrinsics=args.intrinsics)


def cmd_run(args: argparse.Namespace) -> int:
    from .export import export, parse_formats
    from .io import load
    from .metrics import load_truth
    from .pipeline import run
    from .save import check_outdir, save

    formats = parse_formats(args.export) if args.export else ()
    check_outdir(args.output)  # before the run: it may be long
    config = _run_config(args)
    truth = load_truth(args.truth) if args.truth else None
    motion = load(args.input, **asdict(config.load))
    result = run(motion, config, truth)
    save(result, args.output)
    if formats:
        export(args.output / "result.npz", ",".join(formats), args.output)
    if args.render:
        from .render import render

        shown = [result.outputs[0], result.final] if len(result.outputs) > 1 else result.outputs
        render(shown, result.mass, args.output / "video.mp4")
    if not args.quiet:
        print(format_table(result.metrics))
    if result.failed:
        log.error("stage %s failed: %s; wrote the %s result", result.failed.name, result.failed.message,
                  result.final.name)
        return 3
    return 0


def cmd_batch(args: argparse.Namespace) -> int:
    from .batch import run_batch

    doc = run_batch(args.input_dir, args.output, _run_config(args), jobs=args.jobs, engine=args.engine,
                    address=args.address, pattern=args.pattern, timeout=args.timeout, force=args.force,
                    truth_dir=args.truth_dir, progress=not args.quiet)
    return 1 if doc["counts"]["failed"] else 0


def format_table(metrics: dict[str, dict]) -> str:
    """Plain-text table: one row per figure, one column per stage, the figure's unit last."""
    from .report import METRICS

    stages = list(metrics)
    lines = [f"{'figure':<34}" + "".join(f"{s:>14}" for s in stages) + "  unit"]
    for key, (label, unit, _better) in METRICS.items():
        vals = [metrics[s].get(key) for s in stages]
        if all(v is None or v != v for v in vals):
            continue
        cells = "".join(f"{'–':>14}" if v is None or v != v else f"{v:>14.2f}" for v in vals)
        lines.append(f"{label[:33]:<34}{cells}  {unit}")
    lines += [f"contact labels ({s}): {metrics[s]['contact_labels']}" for s in stages]
    return "\n".join(lines)


def cmd_metrics(args: argparse.Namespace) -> int:
    from .body import body_and_com
    from .config import RunConfig
    from .io.result import is_result_file, read_result
    from .metrics import compute_metrics, load_truth
    from .pipeline import evaluate_input, resolve_mass
    from .report import json_safe

    if args.output is not None and args.output.resolve() == args.file.resolve():
        raise InputError("-o would overwrite the input; choose another path")
    truth = load_truth(args.truth) if args.truth else None
    mass, mass_source = resolve_mass(RunConfig(mass=args.mass), truth)
    if is_result_file(args.file):
        out = read_result(args.file)
        # a result with forces wrote the dynamics' COM: the implied-force figures are then the joints' own, as the run
        # reported them
        body_com = None if out.forces is None else body_and_com(out.motion.joints, out.motion.joint_names, out.mass,
                                                                 out.sex)[1]
        name, figures = out.name, compute_metrics(out.motion, out.floor, out.contacts, out.com, out.mass,
                                                  out.forces, truth, body_com=body_com)
    else:
        motion = _load(args, args.file)
        out = evaluate_input(motion, mass, RunConfig())
        name, figures = "input", compute_metrics(out.motion, out.floor, out.contacts, out.com, mass, None, truth)
    print(format_table({name: figures}))
    if args.output is None:
        return 0
    path = args.output
    from .io.atomic import write_text_atomic

    write_text_atomic(path, json.dumps(json_safe({"file": str(args.file), "truth": str(args.truth) if args.truth
                                                else None, "mass_kg": mass, "mass_source": mass_source,
                                                "stage": name, "metrics": figures}), indent=2))
    log.info("wrote %s", path)
    return 0


def cmd_convert(args: argparse.Namespace) -> int:
    motion = _load(args, args.input)
    if args.output.resolve() == args.input.resolve():
        raise InputError("output would overwrite the input; choose another path")
    if args.output.suffix.lower() == ".bvh":
        from .io.bvh import write_bvh

        write_bvh(motion, args.output)
    else:
        from .io.writers import write_joints

        write_joints(motion, args.output)
    log.info("wrote %s", args.output)
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    m = _load(args, args.input)
    info = {"frames": m.n_frames, "fps": m.fps, "duration_s": round(m.duration, 3),
            "body_height_m": round(m.body_height(), 3), "root_relative": m.root_relative,
            **{k: v for k, v in m.source.items() if k != "gaps_interpolated"},
            "gaps_interpolated": len(m.source.get("gaps_interpolated", []))}
    print(json.dumps(info, indent=2, default=str))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from .export import export

    export(args.result, args.format, args.output)
    return 0


def _video_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, e.g. 640x480, got {text!r}") from None
    return width, height


def cmd_render(args: argparse.Namespace) -> int:
    from .io.result import read_result
    from .render import compare_output, render

    result = read_result(args.result)
    outputs = [result] if args.compare is None else [
        compare_output(args.compare, result.mass, result.motion.fps, args.skeleton, args.up, args.units), result]
    render(outputs, result.mass, args.output, size=args.size, fps=args.fps, png=args.png)
    return 0


def cmd_train_contacts(args: argparse.Namespace) -> int:
    from .contacts.card import write_card
    from .contacts.train import TrainConfig, evaluate_forceplate_noisy, evaluate_mediapipe, train

    if not (args.data / "forceplate").is_dir():
        raise InputError(f"--data {args.data}: no forceplate/ folder (expected the ../shared/data layout)")
    config = TrainConfig()
    model = train(args.data, config)
    if args.evaluate:
        model.card = {"forceplate_noisy_loto": evaluate_forceplate_noisy(args.data, config),
                      "mediapipe33": evaluate_mediapipe(model, args.data)}
        write_card(model, args.output.with_suffix(".md"))
    model.save(args.output)
    log.info("wrote %s", args.output)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from .bench import DEFAULT_LENGTHS_S, benchmark, write
    from .config import load_config

    only = [g.strip() for g in args.only.split(",") if g.strip()] if args.only else None
    try:
        lengths = (tuple(float(s) for s in args.scaling_lengths.split(",")) if args.scaling_lengths
                   else (5.0,) if args.quick else DEFAULT_LENGTHS_S)
    except ValueError:
        raise InputError(f"--scaling-lengths: expected seconds like 5,30,120, got {args.scaling_lengths!r}") from None
    lengths = () if args.no_scaling else lengths
    command = " ".join(["refine bench", f"--data {args.data}", *(["--quick"] if args.quick else []),
                        *([f"--only {','.join(only)}"] if only else []), *(["--no-scaling"] if args.no_scaling else []),
                        *([f"--scaling-lengths {args.scaling_lengths}"] if args.scaling_lengths else []),
                        *([f"--config {args.config}"] if args.config else []), f"-o {args.output}"])
    doc = benchmark(args.data, load_config(args.config), command, quick=args.quick, only=only,
                    scaling_lengths=lengths, config_path=args.config)
    md, _ = write(doc, args.output)
    log.info("wrote %s and bench.json", md)
    for line in doc["failures"]:
        log.error("failed: %s", line)
    return 3 if doc["failures"] else 0


COMMANDS = {"run": cmd_run, "train-contacts": cmd_train_contacts, "metrics": cmd_metrics, "convert": cmd_convert,
            "export": cmd_export, "render": cmd_render, "batch": cmd_batch,
            "inspect": cmd_inspect, "bench": cmd_bench}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    _setup_logging(args)
    try:
        return COMMANDS[args.command](args)
    except RefineError as exc:
        log.error("error: %s", exc)
        return exc.exit_code
    except KeyboardInterrupt:
        log.error("interrupted")
        return 130
    except Exception as exc:  # an internal bug: say so plainly, traceback with -v
        if args.verbose:
            raise
        log.error("internal error: %s: %s (rerun with -v for the traceback, and please report it)",
                  type(exc).__name__, exc)
        return 1


if __name__ == "__main__":
    sys.exit(main())
