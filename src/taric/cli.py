"""The ``taric`` command line. It only builds configs and calls library entry points."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from taric.config import PLATFORM_TAU_TRAV, TaricConfig

ABLATIONS = ("full", "no_cue_extraction", "2d_memory", "no_grounding", "paper_bootstrap", "paper_literal")


def _demo(args: argparse.Namespace) -> int:
    from taric.demo import run_demo

    config = TaricConfig.for_platform(args.platform).ablation(args.ablation)
    result = run_demo(seed=args.seed, max_steps=args.max_steps, config=config, verbose=not args.quiet)
    outcome = "SUCCESS" if result.success else "FAILURE"
    print(
        f"{outcome}: {result.steps} steps, final distance {result.final_distance_m:.1f} m, "
        f"path {result.path_length_m:.1f} m, entered pond: {result.entered_pond}, "
        f"modes {result.modes}, perception failures {result.perception_failures}"
    )
    return 0 if result.success else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="taric", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    demo = commands.add_parser("demo", help="run a scripted planar episode of the navigator")
    demo.add_argument("--seed", type=int, default=0, help="seed of the perception noise and the memory")
    demo.add_argument("--platform", choices=sorted(PLATFORM_TAU_TRAV), default="scout_mini")
    demo.add_argument("--ablation", choices=ABLATIONS, default="full")
    demo.add_argument("--max-steps", type=int, default=600, help="step budget (one step = 1 s)")
    demo.add_argument("--quiet", action="store_true", help="print only the outcome")
    demo.set_defaults(run=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``taric`` console script; returns the exit status."""
    args = build_parser().parse_args(argv)
    return int(args.run(args))


if __name__ == "__main__":
    sys.exit(main())
