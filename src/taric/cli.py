"""The ``taric`` command line. It only builds configs and calls library entry points."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from taric.config import ABLATIONS, PLATFORM_TAU_TRAV, TaricConfig
from taric.perception.spec import add_vlm_flags, make_perception, vlm_spec_from_args

__all__ = ["ABLATIONS", "add_vlm_flags", "build_parser", "build_vlm", "main"]


def _demo(args: argparse.Namespace) -> int:
    from taric.demo import run_sim_demo
    from taric.sim.episode import EpisodeConfig

    out = Path(args.out if args.out is not None else f"runs/demo/{args.scene}-e{args.episode}-s{args.seed}")
    writable_folder(out, "--out")  # before any simulation
    config = TaricConfig.for_platform(args.platform).ablation(args.ablation)
    perception = build_vlm(args) if args.vlm else None
    output = run_sim_demo(
        scene=args.scene,
        platform=args.platform,
        episode=args.episode,
        seed=args.seed,
        out_dir=out,
        config=config,
        perception=perception,
        verbose=not args.quiet,
        episode_config=EpisodeConfig(time_budget_s=args.time_budget_s),
        rerun_path=args.rerun,
    )
    print(output.summary())
    return 0


def build_vlm(args: argparse.Namespace):
    """The perception backend the ``--vlm`` flags ask for (``taric.perception.spec``); SystemExit with
    one line when the flags do not make a valid ``VLMSpec``."""
    try:
        return make_perception(vlm_spec_from_args(args))
    except ValueError as error:
        raise SystemExit(f"taric: {error}") from None


def _perceive(args: argparse.Namespace) -> int:
    from PIL import Image, UnidentifiedImageError

    from taric.perceive import perceive_image

    image = Path(args.image)
    if not image.is_file():
        raise SystemExit(f"taric perceive: no such image file: {image}")
    try:
        with Image.open(image) as opened:
            opened.verify()
    except (UnidentifiedImageError, OSError) as error:
        raise SystemExit(f"taric perceive: {image} is not an image PIL can read ({error})") from None
    writable_folder(Path(args.out), "--out")
    report = perceive_image(
        args.image,
        args.instruction,
        build_vlm(args),
        out_dir=args.out,
        hfov_deg=args.hfov_deg,
        config=TaricConfig.for_platform(args.platform),
    )
    print(report.summary())
    return 0


def writable_folder(path: Path, flag: str) -> None:
    """Create ``path`` (and its parents) and check that a file can be written there; SystemExit with
    one line naming ``flag`` otherwise."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".taric-write-check"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as error:
        raise SystemExit(f"taric: {flag} {path} cannot be written: {error.strerror or error}") from None


def non_negative_int(text: str) -> int:
    """An int >= 0 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an int >= 0, actual value: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an int >= 0, actual value: {value}")
    return value


class HelpFormatter(argparse.HelpFormatter):
    """Shows each option's default after its help, unless the help already says it or there is none."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (
            "default" in text
            or action.default is None
            or action.default is False
            or action.default == argparse.SUPPRESS
            or not action.option_strings
        ):
            return text
        return f"{text} (default: %(default)s)" if text else "default: %(default)s"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="taric", description=__doc__, formatter_class=HelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    demo = commands.add_parser(
        "demo",
        help="run one simulated episode and write a PNG of it",
        description="Run one simulated episode with TARIC and write a PNG of how it went.",
    )
    demo.add_argument("--scene", choices=("wild", "suburban"), default="wild")
    demo.add_argument("--platform", choices=sorted(PLATFORM_TAU_TRAV), default="scout_mini")
    demo.add_argument("--episode", type=non_negative_int, default=0, help="episode index of the set --seed")
    demo.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of the episode set and of every random stream"
    )
    demo.add_argument("--ablation", choices=ABLATIONS, default="full")
    demo.add_argument(
        "--out", default=None, help="folder for demo.png (default: runs/demo/SCENE-eEPISODE-sSEED)"
    )
    demo.add_argument(
        "--time-budget-s", type=float, help="simulated time budget (default: from the shortest path)"
    )
    demo.add_argument("--quiet", action="store_true", help="print only the outcome")
    demo.add_argument("--rerun", metavar="FILE", help="also write a Rerun recording (.rrd; extra [viz])")
    add_vlm_flags(demo)
    demo.set_defaults(run=_demo)

    perceive = commands.add_parser(
        "perceive",
        help="run one perception step of a real VLM on an image",
        description="Run one TARIC perception step of a real VLM on an image and draw what it saw.",
    )
    perceive.add_argument("image", help="an RGB image file (PNG, JPEG, ...)")
    perceive.add_argument("--instruction", required=True, help="the navigation instruction")
    perceive.add_argument(
        "--hfov-deg", type=float, default=90.0, help="the camera's horizontal field of view"
    )
    perceive.add_argument("--platform", choices=sorted(PLATFORM_TAU_TRAV), default="scout_mini")
    perceive.add_argument("--out", required=True, help="folder for perception.png and perception.json")
    add_vlm_flags(perceive, required=True)
    perceive.set_defaults(run=_perceive)

    from taric import replay
    from taric.eval import cli as eval_cli

    replay.register(commands)
    eval_cli.register(commands)
    for sub in commands.choices.values():
        sub.formatter_class = HelpFormatter
        for action in sub._actions:
            if (
                action.help is None
                and action.option_strings
                and action.default is not None
                and action.default is not False
            ):
                action.help = "(default: %(default)s)"
        if sub.description is None:
            help_text = next(a.help for a in commands._choices_actions if a.dest == sub.prog.split()[-1])
            assert help_text is not None  # every command above is added with a help
            sub.description = help_text[0].upper() + help_text[1:] + "."
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``taric`` console script; returns the exit status. A bad value or an
    unusable file that reaches here (ValueError, OSError) ends in one line on stderr and status 2,
    Ctrl-C in one line and status 130, never a traceback."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except (ValueError, OSError) as error:
        print(f"taric {args.command}: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"taric {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
