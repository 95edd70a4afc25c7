"""Tiny random Qwen2-VL, Qwen2.5-VL and Qwen3-VL models and a freshly trained tokenizer.

Nothing is downloaded: the tokenizer is a byte-level BPE trained here with Qwen's special tokens,
the models are built from configs with random weights. Shared by tests/test_qwen_local.py and
benchmarks/bench_vlm.py.
"""

from __future__ import annotations

import json

import torch
import transformers
from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers

SPECIAL_TOKENS = [
    "<|endoftext|>",
    "<|im_start|>",
    "<|im_end|>",
    "<|vision_start|>",
    "<|vision_end|>",
    "<|image_pad|>",
    "<|video_pad|>",
]
CORPUS = [
    '{"scores": [0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0]}',
    '{"coarse": [0.2, 0.3], "mid": [0.4], "fine": [0.5, 0.6]}',
    '{"goal": "red library entrance", "exploration": "path between the teaching building and the lawn"}',
    "The image is divided into 12 numbered tiles (numbers drawn in each tile). Score from 0 to 1.",
    "Reply with JSON only, no explanation. Format: sector, traversability, road, grass, water.",
    "0 1 2 3 4 5 6 7 8 9 [ ] { } \" ' : , . - user assistant system",
]


def train_tokenizer():
    """A Qwen2Tokenizer over a byte-level BPE vocabulary trained on a small corpus."""
    bpe = Tokenizer(models.BPE())
    bpe.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    bpe.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(
        vocab_size=420,
        special_tokens=SPECIAL_TOKENS,
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        show_progress=False,
    )
    bpe.train_from_iterator(CORPUS * 4, trainer)
    model = json.loads(bpe.to_str())["model"]
    return transformers.Qwen2Tokenizer(
        vocab=model["vocab"],
        merges=[tuple(merge) for merge in model["merges"]],
        extra_special_tokens=SPECIAL_TOKENS[1:],
    )


def _token_ids(tokenizer) -> dict[str, int]:
    ids = dict(zip(SPECIAL_TOKENS, tokenizer.convert_tokens_to_ids(SPECIAL_TOKENS), strict=True))
    return {
        "image_token_id": ids["<|image_pad|>"],
        "video_token_id": ids["<|video_pad|>"],
        "vision_start_token_id": ids["<|vision_start|>"],
        "vision_end_token_id": ids["<|vision_end|>"],
    }


def _text_config(tokenizer, rope: dict, **extra) -> dict:
    end = tokenizer.convert_tokens_to_ids("<|im_end|>")
    return {
        "vocab_size": len(tokenizer),
        "hidden_size": 32,
        "intermediate_size": 64,
        "num_hidden_layers": 2,
        "num_attention_heads": 2,
        "num_key_value_heads": 1,
        "bos_token_id": tokenizer.pad_token_id,
        "eos_token_id": end,
        "pad_token_id": tokenizer.pad_token_id,
        "rope_parameters": {"rope_type": "default", "rope_theta": 10000.0, **rope},
        **extra,
    }


def image_processor(patch_size: int, **extra):
    side = 2 * patch_size  # one merged token
    return transformers.Qwen2VLImageProcessorPil(
        patch_size=patch_size, merge_size=2, min_pixels=side**2, max_pixels=16 * side**2, **extra
    )


def build_families(tokenizer) -> dict[str, tuple]:
    """Tiny random models of the three families, each with its matching image processor."""
    torch.manual_seed(0)
    vision = {"depth": 2, "hidden_size": 32, "intermediate_size": 64, "num_heads": 2, "out_hidden_size": 32}
    qwen25 = transformers.Qwen2_5_VLConfig(
        text_config=_text_config(tokenizer, {"mrope_section": [2, 3, 3]}),
        vision_config={**vision, "patch_size": 14, "window_size": 56, "fullatt_block_indexes": [1]},
        **_token_ids(tokenizer),
    )
    qwen3 = transformers.Qwen3VLConfig(
        text_config=_text_config(
            tokenizer, {"mrope_section": [4, 2, 2], "mrope_interleaved": True}, head_dim=16
        ),
        vision_config={
            **vision,
            "patch_size": 16,
            "deepstack_visual_indexes": [1],
            "num_position_embeddings": 64,
        },
        **_token_ids(tokenizer),
    )
    qwen2 = transformers.Qwen2VLConfig(
        text_config=_text_config(tokenizer, {"mrope_section": [2, 3, 3]}),
        vision_config={"depth": 2, "embed_dim": 32, "hidden_size": 32, "mlp_ratio": 2, "num_heads": 2},
        **_token_ids(tokenizer),
    )
    return {
        "qwen2_vl": (transformers.Qwen2VLForConditionalGeneration(qwen2).eval(), image_processor(14)),
        "qwen2_5_vl": (
            transformers.Qwen2_5_VLForConditionalGeneration(qwen25).eval(),
            image_processor(14),
        ),
        "qwen3_vl": (
            transformers.Qwen3VLForConditionalGeneration(qwen3).eval(),
            image_processor(16, image_mean=[0.5] * 3, image_std=[0.5] * 3),
        ),
    }
