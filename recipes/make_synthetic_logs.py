"""Write SYNTHETIC rollout logs (test data, not robot data) for docs, tests and smoke runs.

    python recipes/make_synthetic_logs.py OUT_DIR [--runs 4] [--format native|authors] [--episodes 2]
        [--episode-s 10] [--height 48] [--width 64] [--seed 0]

Each run is a robot walking over box obstacles whose frames show the terrain ahead as bright bands;
the future proprioceptive terrain estimate (the CMS label) is a function of what the frames show.
See ``torchloco.data.synthetic``. The last line printed is JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from torchloco.data import write_authors, write_native
from torchloco.data.synthetic import make_synthetic_log


def main() -> None:
    ap = argparse.ArgumentParser(description="write synthetic CMS rollout logs (test data)")
    ap.add_argument("out_dir")
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--format", choices=["native", "authors"], default="native")
    ap.add_argument("--episodes", type=int, default=2, help="episodes per run (the authors' format: 1)")
    ap.add_argument("--episode-s", type=float, default=10.0, help="[s] per episode")
    ap.add_argument("--control-hz", type=float, default=100.0)
    ap.add_argument("--camera-hz", type=float, default=15.0)
    ap.add_argument("--height", type=int, default=48)
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    out = Path(a.out_dir)
    written = []
    for r in range(a.runs):
        name = f"synthetic_{r:03d}"
        log = make_synthetic_log(
            name, seed=a.seed * 1000 + r, n_episodes=1 if a.format == "authors" else a.episodes, episode_s=a.episode_s,
            control_hz=a.control_hz, camera_hz=a.camera_hz, height=a.height, width=a.width,
            with_velocity=a.format == "native",
        )  # fmt: skip
        (write_native if a.format == "native" else write_authors)(log, out / name)
        written.append({"run": name, "steps": len(log), "frames": int(log.frames.batch_size[0])})
    print(json.dumps({"out_dir": str(out), "format": a.format, "runs": written}))


if __name__ == "__main__":
    main()
