"""Run a deployed system as the robot does: 100 Hz control, g_i at 15 Hz, on the simulator or a log.

    python recipes/deploy.py --policy pretrained:blind_stairs_g0 --backend sim --seconds 10 --record runs/deploy/sim
    python recipes/deploy.py --policy runs/deploy/sim/system/deployment.json --backend replay \\
        --log runs/deploy/sim/authors --record runs/deploy/replay
    python recipes/deploy.py --policy pretrained:blind_stairs_g0 --export-only --out deploy/ --format onnx

``--policy`` is a deployment manifest (``deployment.json``) or a policy behind ``g_0`` (an export,
``pretrained:NAME`` or an adaptation checkpoint): the latter is first exported split (head, ``g_0``,
``--vision``'s ``g_i``) into ``--out`` (default ``<record>/system``, else a temporary folder), so
its latents are seen, recorded and compared. ``--backend sim`` walks one simulated A1 (``--pace
realtime`` or ``fast``); ``--backend replay`` runs ``--log`` (native or authors' run folder)
through the system and reports how its latents differ from the logged ones. ``--record DIR``
writes the run in both log formats (``DIR/native``, ``DIR/authors``). The last line is the report
as one JSON object (timing: per-loop latency percentiles [ms] and missed deadlines).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path


def _system(args) -> Path:
    """The manifest to run: ``--policy`` itself, or the split export of it."""
    from torchloco.deploy.networks import MANIFEST_FORMAT

    p = Path(args.policy)
    if p.suffix == ".json" and p.is_file() and json.loads(p.read_text()).get("format") == MANIFEST_FORMAT:
        return p
    from torchloco.deploy.system_export import export_deployment

    out = Path(args.out) if args.out else Path(args.record) / "system" if args.record else Path(tempfile.mkdtemp())
    export_deployment(args.policy, out, fmt=args.format, vision=args.vision, overwrite=args.force)
    print(f"deploy: exported {args.policy} split for the runtime into {out}", file=sys.stderr)
    return out / "deployment.json"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--policy",
        required=True,
        help="deployment.json, or a policy behind g_0 (export / pretrained:NAME / checkpoint)",
    )
    p.add_argument("--vision", help="g_i: a CMS checkpoint or vision export (for a lookahead policy)")
    p.add_argument("--backend", choices=("sim", "replay"), default="sim")
    p.add_argument("--log", help="replay: the run folder to replay (native or authors' format)")
    p.add_argument("--seconds", type=float, default=10.0, help="sim: simulated seconds to run")
    p.add_argument("--pace", choices=("realtime", "fast"), help="default: realtime for sim, fast for replay")
    p.add_argument(
        "--command",
        type=float,
        nargs=3,
        default=(0.4, 0.0, 0.0),
        metavar=("VX", "VY", "WZ"),
        help="sim: velocity command [m/s, m/s, rad/s]",
    )
    p.add_argument("--terrain", default="flat", help="sim: terrain kind (flat, stairs_up, ...)")
    p.add_argument(
        "--camera",
        type=int,
        nargs=2,
        metavar=("W", "H"),
        help="sim: render frames of W x H (default: g_i's size with a vision module, else none)",
    )
    p.add_argument("--record", help="write the run here in both log formats")
    p.add_argument("--out", help="where the split export goes (default <record>/system or a temporary folder)")
    p.add_argument("--format", choices=("torchscript", "onnx"), default="torchscript", help="of the split export")
    p.add_argument("--export-only", action="store_true", help="write the split export to --out and stop")
    p.add_argument("--priority", type=int, help="real-time priority (SCHED_FIFO 1-99) of the runtime's threads")
    p.add_argument("--force", action="store_true", help="replace an existing split export")
    args = p.parse_args(argv)

    from torchloco.configutil import strict_json
    from torchloco.deploy.networks import load_deployment
    from torchloco.deploy.export_record import ExportError
    from torchloco.deploy.recorder import RunRecorder
    from torchloco.deploy.runtime import Runtime, RuntimeConfig

    try:
        manifest = _system(args)
        if args.export_only:
            print(json.dumps({"manifest": str(manifest), **json.loads(manifest.read_text())}))
            return 0
        system = load_deployment(manifest)
    except (ExportError, FileExistsError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.backend == "replay":
        if not args.log:
            p.error("--backend replay needs --log RUN_DIR")
        from torchloco.deploy.replay import ReplayRobot

        robot = ReplayRobot(args.log)
        duration = None
    else:
        from torchloco.deploy.sim_backend import SimRobot

        camera = (
            {"width": args.camera[0], "height": args.camera[1]}
            if args.camera
            else {"width": system.vision.width, "height": system.vision.height}
            if system.vision
            else None
        )
        rate = system.vision.camera_rate if system.vision else 15.0
        robot = SimRobot(
            terrain={args.terrain: 1.0}, camera=camera, camera_rate=rate, latency_steps=system.actuation["action_delay"]
        )
        duration = args.seconds
    pace = args.pace or ("realtime" if args.backend == "sim" else "fast")
    recorder = RunRecorder(args.record) if args.record else None
    cfg = RuntimeConfig(duration=duration, pace=pace, command=(*args.command, 0.0), priority=args.priority)
    report = Runtime(system, robot, cfg, recorder=recorder).run().to_dict()
    if args.backend == "replay":
        from torchloco.data.io import read_run
        from torchloco.deploy.replay import compare_latents

        if recorder is not None:
            report["latents_vs_log"] = compare_latents(read_run(Path(args.record) / "native"), robot.log)
        else:
            report["latents_vs_log"] = "record the replay (--record DIR) to compare its latents with the log's"
    print(json.dumps(strict_json(report)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
