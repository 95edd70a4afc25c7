"""Model calls, tokens and parse time per perception step, for each scoring strategy.

    python benchmarks/bench_vlm.py [--steps 3]

Runs ``TaricNavigator.perceive`` (exploration tiles + goal pyramid + sectors) with
``QwenLocalPerception`` on tiny random Qwen2.5-VL and Qwen3-VL models (nothing downloaded, extra
``[hf]``). Random weights reply nonsense, so the figures measure the machinery: how many calls and
prompt tokens a strategy costs per step and how long parsing takes. The tiny image processor caps an
image at 16 merged vision tokens (a real Qwen-VL processor gives a 640x480 image ~390), and latency
is that of the tiny models, not of a real one.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import torch

from conftest import CAMERA, make_obs
from taric.config import TaricConfig
from taric.navigator import TaricNavigator
from taric.perception.qwen_local import QwenLocalPerception
from taric.perception.vlm import VLMConfig
from tiny_qwen import build_families, train_tokenizer


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--max-new-tokens", type=int, default=32)
    args = parser.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(1)
    tokenizer = train_tokenizer()
    families = build_families(tokenizer)
    print(f"torch {torch.__version__}, {args.steps} steps, {args.max_new_tokens} new tokens at most per call")
    print(
        "| family | strategy | calls/step | prompt tokens/step | completion tokens/step "
        "| parse ms/step | latency s/step |"
    )
    print("|---|---|---|---|---|---|---|")
    for family in ("qwen2_5_vl", "qwen3_vl"):
        model, image_processor = families[family]
        for strategy in ("overlay", "crops"):
            backend = QwenLocalPerception(
                model=model,
                tokenizer=tokenizer,
                image_processor=image_processor,
                max_new_tokens=args.max_new_tokens,
                config=VLMConfig(strategy=strategy),
            )
            navigator = TaricNavigator(TaricConfig(), backend, CAMERA, np.random.default_rng(0))
            navigator.reset(
                "Deliver the package to the red library entrance. Follow the path along the lawn."
            )
            backend.stats.reset()
            for step in range(args.steps):
                navigator.perceive(make_obs(1.0 * step, 0.0, math.radians(5.0 * step), stamp_s=step))
            s, n = backend.stats, args.steps
            print(
                f"| {family} | {strategy} | {s.calls / n:.0f} | {s.prompt_tokens / n:.0f} | "
                f"{s.completion_tokens / n:.0f} | {1e3 * s.parse_s / n:.2f} | {s.latency_s / n:.2f} |"
            )


if __name__ == "__main__":
    main()
