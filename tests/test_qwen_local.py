"""QwenLocalPerception on tiny random Qwen2-VL, Qwen2.5-VL and Qwen3-VL models (nothing downloaded).

The models are built from configs with random weights and a byte-level BPE tokenizer trained here
with Qwen's special tokens, so every question runs the real path: chat text, image patches
through the vision tower, greedy generation, parsing. Random weights reply nonsense, so the
checks are the degradation contract: None (or a valid reply, if nonsense happens to parse),
everything counted, nothing raised.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")

from PIL import Image  # noqa: E402

from conftest import CAMERA, make_obs  # noqa: E402
from taric.config import TaricConfig  # noqa: E402
from taric.cues import image_box, tile_boxes  # noqa: E402
from taric.navigator import TaricNavigator  # noqa: E402
from taric.perception.qwen_local import QwenLocalPerception, qwen_chat_text  # noqa: E402
from taric.perception.vlm import VLMConfig, split_instruction  # noqa: E402
from taric.types import Guidance, Phrases  # noqa: E402
from tiny_qwen import SPECIAL_TOKENS, build_families, image_processor, train_tokenizer  # noqa: E402

INSTRUCTION = "Go to the red library entrance, follow the path along the lawn."
# The official Qwen3-VL template's rendering of one user turn (system and tool branches dropped).
QWEN3_STYLE_TEMPLATE = (
    "{%- for message in messages -%}"
    "{{- '<|im_start|>' + message['role'] + '\\n' -}}"
    "{%- for content in message['content'] -%}"
    "{%- if content['type'] == 'image' -%}{{- '<|vision_start|><|image_pad|><|vision_end|>' -}}"
    "{%- elif content['type'] == 'text' -%}{{- content['text'] -}}{%- endif -%}"
    "{%- endfor -%}"
    "{{- '<|im_end|>\\n' -}}"
    "{%- endfor -%}"
    "{%- if add_generation_prompt -%}{{- '<|im_start|>assistant\\n' -}}{%- endif -%}"
)
MAX_NEW_TOKENS = 12


@pytest.fixture(scope="module")
def tokenizer():
    """A Qwen2Tokenizer over a byte-level BPE vocabulary trained on a small corpus."""
    return train_tokenizer()


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """Tiny models only pay for thread hand-offs (4x slower on a busy 2-core machine)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def families(tokenizer) -> dict[str, tuple]:
    """Tiny random models of the three families, each with its matching image processor."""
    return build_families(tokenizer)


def _perception(families, tokenizer, family: str, **kwargs) -> QwenLocalPerception:
    model, image_processor = families[family]
    kwargs.setdefault("max_new_tokens", MAX_NEW_TOKENS)
    return QwenLocalPerception(model=model, tokenizer=tokenizer, image_processor=image_processor, **kwargs)


class _VisionSpy:
    """Records the patches and grids that reach the vision tower."""

    def __init__(self, model) -> None:
        self.patches: list[int] = []
        self.grids: list[list[int]] = []
        self.handle = model.model.visual.register_forward_hook(self._hook, with_kwargs=True)

    def _hook(self, module, args, kwargs, output) -> None:
        self.patches.append(int(args[0].shape[0]))
        self.grids.extend(kwargs["grid_thw"].tolist())

    def __enter__(self) -> _VisionSpy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.handle.remove()


FAMILIES = ["qwen2_vl", "qwen2_5_vl", "qwen3_vl"]
PROCESSORS = {
    "qwen2_vl": "Qwen2VLProcessor",
    "qwen2_5_vl": "Qwen2_5_VLProcessor",
    "qwen3_vl": "Qwen3VLProcessor",
}


@pytest.mark.parametrize("family", FAMILIES)
def test_image_tokens_match_the_vision_grids(families, tokenizer, family):
    """Each image adds its placeholder pair plus grid_t*grid_h*grid_w/merge^2 image tokens."""
    perception = _perception(families, tokenizer, family)
    image = Image.new("RGB", (640, 480), (90, 140, 60))
    lengths, image_tokens = [], []
    for n_images in range(4):
        inputs = perception.model_inputs("Score the tiles.", [image] * n_images)
        lengths.append(inputs["input_ids"].shape[1])
        image_tokens.append(int(inputs["mm_token_type_ids"].sum()))
        assert inputs["attention_mask"].shape == inputs["input_ids"].shape
        if n_images:
            grids = inputs["image_grid_thw"]
            assert grids.shape == (n_images, 3)
            assert inputs["pixel_values"].shape[0] == int(grids.prod(dim=-1).sum())
            assert image_tokens[-1] == int(grids.prod(dim=-1).sum()) // 4
    per_image = image_tokens[1]
    assert per_image > 1
    assert image_tokens == [k * per_image for k in range(4)]
    assert np.diff(lengths).tolist() == [per_image + 2] * 3  # + <|vision_start|>, <|vision_end|>


def _official_processor(family: str, perception: QwenLocalPerception):
    """transformers' own Qwen-VL processor without its video part, so without torchvision.

    Its ``__init__`` looks up the video processor class, which imports torchvision, so the
    attributes it would set are set here; skipped if a transformers release renames them.
    """
    cls = getattr(transformers, PROCESSORS[family])
    processor = cls.__new__(cls)
    tokens = {
        "image": "<|image_pad|>",
        "video": "<|video_pad|>",
        "vision_start": "<|vision_start|>",
        "vision_end": "<|vision_end|>",
    }
    for name, token in tokens.items():
        setattr(processor, f"{name}_token", token)
        setattr(processor, f"{name}_token_id", perception.tokenizer.convert_tokens_to_ids(token))
    processor.tokenizer = perception.tokenizer
    processor.image_processor = perception.image_processor
    processor.video_processor = None
    processor.chat_template = None
    return processor


@pytest.mark.parametrize("family", FAMILIES)
def test_inputs_agree_with_the_official_processor(families, tokenizer, family):
    perception = _perception(families, tokenizer, family)
    images = [Image.new("RGB", (640, 480), (9, 80, 200)), Image.new("RGB", (224, 100), (200, 1, 3))]
    ours = perception.model_inputs("Score it.", images)
    try:
        theirs = _official_processor(family, perception)(
            text=[perception.render("Score it.", len(images))], images=images, return_tensors="pt"
        )
    except (AttributeError, TypeError) as error:  # pragma: no cover - depends on transformers internals
        pytest.skip(f"transformers' processor cannot be assembled without torchvision: {error!r}")
    assert set(ours) <= set(theirs)
    for name, value in ours.items():
        assert torch.equal(value, theirs[name]), name


def test_builtin_rendering_matches_the_chat_template(families, tokenizer):
    """Without a template the turn renders as Qwen3-VL's template does, and Qwen2.5 adds its system."""
    qwen3 = _perception(families, tokenizer, "qwen3_vl")
    assert qwen3.chat_template is None
    builtin = qwen3.render("Score it.", 2)
    qwen3.chat_template = QWEN3_STYLE_TEMPLATE
    assert qwen3.render("Score it.", 2) == builtin
    assert builtin == (
        "<|im_start|>user\n<|vision_start|><|image_pad|><|vision_end|>"
        "<|vision_start|><|image_pad|><|vision_end|>Score it.<|im_end|>\n<|im_start|>assistant\n"
    )
    qwen25 = _perception(families, tokenizer, "qwen2_5_vl")
    assert qwen25.render("Score it.", 0) == qwen_chat_text("Score it.", 0, "You are a helpful assistant.")
    assert qwen25.render("Score it.", 0).startswith("<|im_start|>system\nYou are a helpful assistant.")


def _valid_or_none(scores, n: int) -> bool:
    if scores is None:
        return True
    scores = np.asarray(scores)
    return scores.shape == (n,) and bool(np.all((scores >= 0.0) & (scores <= 1.0)))


@pytest.mark.parametrize("family", FAMILIES)
def test_every_question_runs_and_degrades(families, tokenizer, family):
    """Instruction, tiles, pyramid and sectors go through the model; nonsense is counted, not raised."""
    perception = _perception(families, tokenizer, family)
    obs = make_obs(0.0, 0.0, 0.0)
    boxes = tile_boxes(image_box(CAMERA), 2, 2)
    with _VisionSpy(perception.model) as spy:
        phrases = perception.parse_instruction(INSTRUCTION)
        tiles = perception.score_tiles(obs, boxes, "red library entrance")
        pyramid = perception.score_pyramid(obs, image_box(CAMERA), "red library entrance")
        sectors = perception.score_sectors(obs, 10)

    # one image each for tiles and sectors, three for the pyramid; none for the instruction
    assert len(spy.grids) == 5
    assert sum(spy.patches) == sum(math.prod(grid) for grid in spy.grids)
    assert isinstance(phrases, Phrases)
    assert _valid_or_none(tiles, 4)
    assert _valid_or_none(sectors, 10)
    assert pyramid is None or [len(level) for level in pyramid] == [6, 24, 96]
    stats = perception.stats
    answered = sum(value is not None for value in (tiles, pyramid, sectors))
    assert stats.calls == 4
    assert stats.failed_calls == 0
    assert stats.rejected_replies == sum(stats.reasons.values())
    assert stats.rejected_replies >= 3 - answered
    assert stats.rejected_replies > 0  # random weights do not write valid JSON for all four
    if any(reason.startswith("instruction:") for reason in stats.reasons):
        assert phrases == split_instruction(INSTRUCTION)
    assert stats.prompt_tokens > 5 * 4  # at least the image tokens
    assert 4 <= stats.completion_tokens <= 4 * MAX_NEW_TOKENS
    assert stats.latency_s > 0.0


@pytest.mark.parametrize("family", FAMILIES)
def test_crops_send_one_image_per_sector(families, tokenizer, family):
    """With crops, each sector is an image: the vision tower sees n grids, the prompt grows with n."""
    config = VLMConfig(strategy="crops", crop_side_px=96)
    perception = _perception(families, tokenizer, family, config=config, max_new_tokens=2)
    obs = make_obs(0.0, 0.0, 0.0)
    prompt_tokens = []
    for n_sectors in (2, 4):
        before = perception.stats.prompt_tokens
        with _VisionSpy(perception.model) as spy:
            assert _valid_or_none(perception.score_sectors(obs, n_sectors), n_sectors)
        assert len(spy.grids) == n_sectors
        prompt_tokens.append(perception.stats.prompt_tokens - before)
    assert prompt_tokens[1] > prompt_tokens[0] + 2 * 2


@pytest.mark.parametrize("family", FAMILIES)
def test_greedy_replies_are_repeatable(families, tokenizer, family):
    perception = _perception(families, tokenizer, family)
    image = Image.new("RGB", (320, 240), (200, 30, 30))
    first = perception.complete("Score the tiles.", [image], json_object=True)
    second = perception.complete("Score the tiles.", [image], json_object=True)
    assert first == second
    assert 1 <= first.completion_tokens <= MAX_NEW_TOKENS
    assert not any(token in first.text for token in SPECIAL_TOKENS)


@pytest.mark.parametrize("family", FAMILIES)
def test_navigator_step_counts_model_failures(families, tokenizer, family):
    perception = _perception(families, tokenizer, family, max_new_tokens=6)
    navigator = TaricNavigator(TaricConfig(), perception, CAMERA, np.random.default_rng(0))
    navigator.reset(INSTRUCTION)
    guidance = navigator.step(make_obs(0.0, 0.0, 0.0))
    assert isinstance(guidance, Guidance)
    assert perception.stats.calls == 4  # instruction, exploration tiles, goal pyramid, sectors
    step_failures = sum(n for reason, n in perception.stats.reasons.items() if not reason.startswith("instr"))
    assert navigator.stats.steps == 1
    assert navigator.stats.perception_failures == step_failures
    assert step_failures > 0


def test_a_failing_call_is_counted(families, tokenizer):
    """A chat template that drops the images makes the call fail: counted as a failed call."""
    perception = _perception(families, tokenizer, "qwen3_vl")
    perception.chat_template = "{{- messages[0]['content'][-1]['text'] -}}"
    assert perception.score_sectors(make_obs(0.0, 0.0, 0.0), 10) is None
    assert perception.stats.failed_calls == 1
    assert perception.stats.reasons == {"sectors: ValueError": 1}


def test_save_and_reload_offline(families, tokenizer, tmp_path, monkeypatch):
    """A directory written by save_pretrained loads by path alone and replies exactly the same."""
    model, image_processor = families["qwen3_vl"]
    model.save_pretrained(tmp_path)
    image_processor.save_pretrained(tmp_path)
    tokenizer.chat_template = QWEN3_STYLE_TEMPLATE
    try:
        tokenizer.save_pretrained(tmp_path)
    finally:
        tokenizer.chat_template = None
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")

    loaded = QwenLocalPerception(str(tmp_path), max_new_tokens=MAX_NEW_TOKENS)
    injected = _perception(families, tokenizer, "qwen3_vl")

    assert type(loaded.model) is type(model)
    assert loaded.model.dtype == torch.float32
    assert loaded.chat_template == QWEN3_STYLE_TEMPLATE
    assert loaded.image_processor.patch_size == 16
    image = Image.new("RGB", (320, 240), (20, 90, 200))
    assert loaded.complete("Score it.", [image], json_object=True) == injected.complete(
        "Score it.", [image], json_object=True
    )


# preprocessor_config.json as the Qwen2.5-VL-7B-Instruct and Qwen3-VL-4B-Instruct checkpoints ship it
CHECKPOINT_IMAGE_CONFIGS = {
    "qwen2_5_vl": {
        "min_pixels": 3136,
        "max_pixels": 12845056,
        "patch_size": 14,
        "temporal_patch_size": 2,
        "merge_size": 2,
        "image_mean": [0.48145466, 0.4578275, 0.40821073],
        "image_std": [0.26862954, 0.26130258, 0.27577711],
        "image_processor_type": "Qwen2VLImageProcessor",
        "processor_class": "Qwen2_5_VLProcessor",
    },
    "qwen3_vl": {
        "size": {"longest_edge": 16777216, "shortest_edge": 65536},
        "patch_size": 16,
        "temporal_patch_size": 2,
        "merge_size": 2,
        "image_mean": [0.5, 0.5, 0.5],
        "image_std": [0.5, 0.5, 0.5],
        "processor_class": "Qwen3VLProcessor",
        "image_processor_type": "Qwen2VLImageProcessorFast",
    },
}


@pytest.mark.parametrize(("family", "grid"), [("qwen2_5_vl", [1, 34, 46]), ("qwen3_vl", [1, 30, 40])])
def test_checkpoint_image_configs_load_without_torchvision(families, tokenizer, tmp_path, family, grid):
    """The checkpoints' own image settings (whatever processor type they name) load into the PIL one."""
    (tmp_path / "preprocessor_config.json").write_text(json.dumps(CHECKPOINT_IMAGE_CONFIGS[family]))
    model, _ = families[family]
    perception = QwenLocalPerception(str(tmp_path), model=model, tokenizer=tokenizer)
    inputs = perception.model_inputs("Score it.", [Image.new("RGB", (640, 480))])
    assert inputs["image_grid_thw"].tolist() == [grid]  # native resolution, rounded to 28 or 32 px
    assert int(inputs["mm_token_type_ids"].sum()) == math.prod(grid) // 4


def test_unsupported_checkpoint_is_named(tmp_path):
    transformers.Qwen2Config(num_hidden_layers=1, hidden_size=16, num_attention_heads=2).save_pretrained(
        tmp_path
    )
    with pytest.raises(ValueError, match=r"'qwen2' checkpoint"):
        QwenLocalPerception(str(tmp_path))


def test_arguments_are_checked(families, tokenizer):
    model, _ = families["qwen3_vl"]
    with pytest.raises(ValueError, match="dtype must be one of"):
        QwenLocalPerception("unused", dtype="float64")
    with pytest.raises(ValueError, match="temperature must be"):
        QwenLocalPerception("unused", temperature=-0.5)
    with pytest.raises(ValueError, match="max_new_tokens must be"):
        QwenLocalPerception("unused", max_new_tokens=0)
    with pytest.raises(ValueError, match="give model_id_or_path"):
        QwenLocalPerception(model=model, tokenizer=tokenizer)
    with pytest.raises(ValueError, match="patch_size 14 does not match the vision tower's patch_size 16"):
        QwenLocalPerception(model=model, tokenizer=tokenizer, image_processor=image_processor(14))


def test_max_new_tokens_defaults_to_the_config(families, tokenizer):
    perception = _perception(
        families, tokenizer, "qwen3_vl", max_new_tokens=None, config=VLMConfig(max_new_tokens=7)
    )
    assert perception.generation_config.max_new_tokens == 7
    assert perception.generation_config.do_sample is False
    sampling = _perception(families, tokenizer, "qwen3_vl", temperature=0.7)
    assert sampling.generation_config.do_sample is True
    assert sampling.generation_config.temperature == 0.7


@pytest.mark.parametrize("missing", ["torch", "transformers"])
def test_missing_dependencies_say_how_to_install(monkeypatch, missing):
    monkeypatch.setitem(sys.modules, missing, None)  # makes `import <missing>` raise ImportError
    with pytest.raises(ImportError, match=r'pip install "taric\[hf\]"'):
        QwenLocalPerception("Qwen/Qwen3-VL-4B-Instruct")
