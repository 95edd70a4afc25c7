"""Success of every TARIC variant on the scripted demo world (a toy, not the paper's benchmark).

python benchmarks/demo_variants.py [--seeds 10]
"""

from __future__ import annotations

import argparse

import numpy as np

from taric.config import TaricConfig
from taric.toy import run_demo

VARIANTS = ("full", "paper_bootstrap", "paper_literal", "no_cue_extraction", "2d_memory", "no_grounding")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    print(f"| variant ({args.seeds} seeds) | success | entered the pond | mean path |")
    print("|---|---|---|---|")
    for variant in VARIANTS:
        results = [run_demo(seed=seed, config=TaricConfig().ablation(variant)) for seed in range(args.seeds)]
        success = sum(result.success for result in results)
        pond = sum(result.entered_pond for result in results)
        path = np.mean([result.path_length_m for result in results])
        print(f"| {variant} | {success}/{args.seeds} | {pond} | {path:.0f} m |")


if __name__ == "__main__":
    main()
