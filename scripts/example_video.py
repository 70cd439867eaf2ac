"""The README's episode GIF: a trained policy passing a cut-out of the default set's test split.

    python -m sadrl.trainers.a2c checkpoint.path=checkpoints/a2c.pt     # the default training run
    python scripts/example_video.py checkpoints/a2c.pt [-o docs/cutout.gif]

It evaluates the checkpoint on the test cut-outs, plays the first one it passes (reaches the
goal), and writes every second frame as a GIF.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sadrl.envs.metrics import Termination  # noqa: E402
from sadrl.evaluate import evaluate  # noqa: E402
from sadrl.evaluation_report import load_policy  # noqa: E402
from sadrl.scenarios.building import ensure_default_set  # noqa: E402
from sadrl.scenarios.cache import load_set  # noqa: E402
from sadrl.video import write_video  # noqa: E402
from sadrl.watch import record_episodes  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("-o", "--output", default=str(ROOT / "docs" / "cutout.gif"))
    parser.add_argument("--kind", default="cutout")
    args = parser.parse_args(argv)
    bank = load_set(ensure_default_set(), "test", kinds=[args.kind])
    policy, _ = load_policy(args.checkpoint, bank)
    result = evaluate(policy, bank)
    passed = (result.codes == int(Termination.GOAL_REACHED)).nonzero().flatten().tolist()
    print(f"{args.checkpoint}: G {100 * result.goal_rate:.0f} % on {result.episodes} test {args.kind} scenarios")
    if not passed:
        print("no test scenario passed: nothing to show", file=sys.stderr)
        return 1
    episodes, ended = record_episodes(policy, bank, [passed[0]], every=2)
    out = write_video(episodes[0], args.output, fps=5.0)
    print(f"scenario {passed[0]}: {ended[0]}; wrote {out} ({out.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
