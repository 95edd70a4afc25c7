"""A VLM backend that runs a Qwen-VL checkpoint in-process with Hugging Face ``transformers``.

``QwenLocalPerception`` implements only ``complete``: one user turn whose content is the images
followed by the prompt text, in the chat format Qwen-VL was trained on, then greedy decoding of
the reply. Prompts, images, parsing and failure counting are ``VLMPerception``'s job.

Install: ``pip install "taric[hf]"`` (torch and transformers >= 5). On a machine without a GPU,
take PyTorch's CPU wheel first (``pip install torch --index-url
https://download.pytorch.org/whl/cpu``), which is a fraction of the size of the CUDA build.

The paper's model (Sec. III-A: one Qwen VLM for every query)::

    from taric.perception.qwen_local import QwenLocalPerception

    perception = QwenLocalPerception("Qwen/Qwen3-VL-4B-Instruct", device="cuda")
    # or "Qwen/Qwen2.5-VL-3B-Instruct", "Qwen/Qwen2.5-VL-7B-Instruct", "Qwen/Qwen2-VL-2B-Instruct",
    # or the path of a local copy (a directory written by ``save_pretrained`` or downloaded with
    # ``hf download``); with ``HF_HUB_OFFLINE=1`` nothing is fetched.

Device and dtype: ``dtype="auto"`` is float32 on ``"cpu"`` and bfloat16 elsewhere (float16 on a
CUDA GPU without bfloat16). The weights take 2 bytes per parameter in bfloat16 (~9 GB for
Qwen3-VL-4B, ~16 GB for Qwen2.5-VL-7B) and 4 in float32; on a CPU every generated token is a pass
over all of them, and the pyramid reply alone is ~600 tokens, so a CPU is for checks and offline
runs, not for driving a robot; use ``device="cuda"`` there.

Decisions:

* **No torchvision.** ``AutoProcessor`` builds Qwen-VL's video processor, which imports
  torchvision, and PyPI's torchvision wheels only import beside the torch build they were made
  for. This backend assembles the inputs itself from the parts that need neither: the
  checkpoint's tokenizer (``AutoTokenizer``) and ``Qwen2VLImageProcessorPil`` (numpy + PIL,
  reading the checkpoint's ``preprocessor_config.json``: patch size, merge size, pixel limits,
  normalisation). Each image's ``<|image_pad|>`` is expanded to ``grid_t * grid_h * grid_w /
  merge_size**2`` tokens, and ``mm_token_type_ids`` (1 at image tokens) lets the model place its
  3D rotary positions, which is what the official processor does.
* **Chat format.** The checkpoint's chat template (the tokenizer's, or an injected processor's)
  renders the turn when there is one. Without one, the built-in rendering is the official
  templates' output for a single user turn: ``<|vision_start|><|image_pad|><|vision_end|>`` per
  image, then the text, then ``<|im_start|>assistant``; Qwen2-VL and Qwen2.5-VL templates add
  their default system turn ("You are a helpful assistant."), Qwen3-VL's add none.
* **Decoding.** ``temperature=0`` is greedy (``do_sample=False``; the checkpoint's sampling
  settings are cleared, its ``repetition_penalty`` kept); ``temperature > 0`` samples with the
  checkpoint's ``top_p``/``top_k``. Generation stops at ``<|im_end|>`` or the checkpoint's EOS
  tokens, or after ``max_new_tokens``. ``json_object`` has no local equivalent (no constrained
  decoding); the prompts ask for JSON and the parser does the rest.
* **Token counts** are the rendered prompt's length (image tokens included) and the number of
  generated tokens (the stop token included), as a server's ``usage`` would report them.
"""

from __future__ import annotations

import copy
import inspect
from collections.abc import Sequence
from typing import Any

from PIL import Image

from taric.perception.vlm import ModelReply, VLMConfig, VLMPerception

__all__ = ["DTYPES", "MODEL_CLASSES", "QwenLocalPerception"]

MODEL_CLASSES = {
    "qwen2_vl": "Qwen2VLForConditionalGeneration",
    "qwen2_5_vl": "Qwen2_5_VLForConditionalGeneration",
    "qwen3_vl": "Qwen3VLForConditionalGeneration",
}
"""The transformers class that loads a checkpoint, by its config's ``model_type``."""

DTYPES = ("auto", "float32", "bfloat16", "float16")

IMAGE_PAD = "<|image_pad|>"
IM_END = "<|im_end|>"
_DEFAULT_SYSTEM = {"qwen2_vl": "You are a helpful assistant.", "qwen2_5_vl": "You are a helpful assistant."}
_INSTALL_HINT = (
    'QwenLocalPerception needs torch and transformers>=5: pip install "taric[hf]" '
    "(on a machine without a GPU, first: pip install torch --index-url "
    "https://download.pytorch.org/whl/cpu)"
)


def _import_hf() -> tuple[Any, Any]:
    try:
        import torch
        import transformers
    except ImportError as error:
        raise ImportError(_INSTALL_HINT) from error
    return torch, transformers


def _image_processor_class(transformers: Any) -> Any:
    """The torchvision-free Qwen-VL image processor of this transformers version."""
    cls = getattr(transformers, "Qwen2VLImageProcessorPil", None)
    if cls is None:  # transformers 4.x: the plain class is numpy + PIL there
        cls = transformers.Qwen2VLImageProcessor
    return cls


def qwen_chat_text(prompt: str, n_images: int, system: str | None = None) -> str:
    """The official Qwen-VL chat templates' rendering of one user turn with images, then the text."""
    turn = "<|vision_start|><|image_pad|><|vision_end|>" * n_images + prompt
    head = f"<|im_start|>system\n{system}<|im_end|>\n" if system else ""
    return f"{head}<|im_start|>user\n{turn}<|im_end|>\n<|im_start|>assistant\n"


class QwenLocalPerception(VLMPerception):
    """``Perception`` from a Qwen-VL model run in this process (Qwen2-VL, Qwen2.5-VL, Qwen3-VL).

    Args:
        model_id_or_path: a hub id (``"Qwen/Qwen3-VL-4B-Instruct"``) or a local checkpoint
            directory; the model, tokenizer and image processor not injected are loaded from it.
        device: where a loaded model runs (``"cpu"``, ``"cuda"``, ``"cuda:1"``, ``"mps"``); an
            injected model stays where it is and receives its inputs on its own device.
        dtype: weights of a loaded model, one of ``DTYPES``; ``"auto"`` is float32 on the CPU
            and bfloat16 (float16 without bfloat16 support) elsewhere.
        max_new_tokens: completion budget of one call; None takes ``config.max_new_tokens``.
        model: an already built ``*ForConditionalGeneration`` (tests inject a tiny one).
        processor: anything with ``.tokenizer`` and ``.image_processor`` (and optionally
            ``.chat_template``), e.g. a transformers Qwen-VL processor.
        tokenizer: the checkpoint's tokenizer, when no ``processor`` is given.
        image_processor: a Qwen-VL image processor, when no ``processor`` is given.
        config: how questions become images and prompts.
        temperature: 0 for greedy, repeatable replies; > 0 samples.
    """

    def __init__(
        self,
        model_id_or_path: str | None = None,
        *,
        device: str = "cpu",
        dtype: str = "auto",
        max_new_tokens: int | None = None,
        model: Any = None,
        processor: Any = None,
        tokenizer: Any = None,
        image_processor: Any = None,
        config: VLMConfig | None = None,
        temperature: float = 0.0,
    ) -> None:
        super().__init__(config)
        if dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {DTYPES}, actual value: {dtype!r}")
        if isinstance(temperature, bool) or not isinstance(temperature, int | float) or not temperature >= 0:
            raise ValueError(f"temperature must be a number >= 0, actual value: {temperature!r}")
        if max_new_tokens is None:
            max_new_tokens = self.vlm_config.max_new_tokens
        if isinstance(max_new_tokens, bool) or not isinstance(max_new_tokens, int) or max_new_tokens < 1:
            raise ValueError(f"max_new_tokens must be an int >= 1, actual value: {max_new_tokens!r}")
        if processor is not None:
            tokenizer = processor.tokenizer if tokenizer is None else tokenizer
            image_processor = processor.image_processor if image_processor is None else image_processor
        if model_id_or_path is None and (model is None or tokenizer is None or image_processor is None):
            raise ValueError(
                "give model_id_or_path, or an injected model with a processor (or a tokenizer "
                "and an image_processor)"
            )
        self._torch, transformers = _import_hf()
        self.temperature = float(temperature)
        self.max_new_tokens = max_new_tokens
        if model is None:
            assert model_id_or_path is not None  # the ValueError above: no model, then an id or path
            model = self._load_model(transformers, model_id_or_path, device, dtype)
        if tokenizer is None:
            tokenizer = transformers.AutoTokenizer.from_pretrained(model_id_or_path)
        if image_processor is None:
            image_processor = _image_processor_class(transformers).from_pretrained(model_id_or_path)
        self.model = model.eval()
        self.tokenizer = tokenizer
        self.image_processor = image_processor
        self.chat_template = getattr(processor, "chat_template", None) or getattr(
            tokenizer, "chat_template", None
        )
        self._check_parts()
        self._accepts_mm_token_types = "mm_token_type_ids" in inspect.signature(model.forward).parameters
        self.generation_config = self._generation_config()

    # -- construction ----------------------------------------------------------------------------

    def _load_model(self, transformers: Any, model_id_or_path: str, device: str, dtype: str) -> Any:
        model_type = transformers.AutoConfig.from_pretrained(model_id_or_path).model_type
        if model_type not in MODEL_CLASSES:
            raise ValueError(
                f"{model_id_or_path!r} is a {model_type!r} checkpoint; QwenLocalPerception loads "
                f"{sorted(MODEL_CLASSES)}"
            )
        model_class = getattr(transformers, MODEL_CLASSES[model_type])
        loaded = model_class.from_pretrained(model_id_or_path, dtype=self._torch_dtype(device, dtype))
        return loaded.to(device)

    def _torch_dtype(self, device: str, dtype: str) -> Any:
        torch = self._torch
        if dtype != "auto":
            return getattr(torch, dtype)
        if device.startswith("cpu"):
            return torch.float32
        if device.startswith("cuda") and not torch.cuda.is_bf16_supported():
            return torch.float16
        return torch.bfloat16

    def _check_parts(self) -> None:
        """The tokenizer, image processor and model must agree on image tokens and patches."""
        model_config = self.model.config
        image_token_id = self.tokenizer.convert_tokens_to_ids(IMAGE_PAD)
        if image_token_id != model_config.image_token_id:
            raise ValueError(
                f"the tokenizer's {IMAGE_PAD} id {image_token_id} is not the model's image_token_id "
                f"{model_config.image_token_id}: tokenizer and model come from different checkpoints"
            )
        vision = model_config.vision_config
        for ours, theirs in (("patch_size", "patch_size"), ("merge_size", "spatial_merge_size")):
            if getattr(self.image_processor, ours) != getattr(vision, theirs):
                raise ValueError(
                    f"image processor {ours} {getattr(self.image_processor, ours)} does not match the "
                    f"vision tower's {theirs} {getattr(vision, theirs)}"
                )

    def _generation_config(self) -> Any:
        config = copy.deepcopy(self.model.generation_config)
        stop = config.eos_token_id
        stop_ids = set(stop if isinstance(stop, list) else [] if stop is None else [stop])
        im_end = self.tokenizer.convert_tokens_to_ids(IM_END)
        if isinstance(im_end, int) and im_end != self.tokenizer.unk_token_id:
            stop_ids.add(im_end)
        pad = self.tokenizer.pad_token_id
        updates: dict[str, Any] = {
            "max_new_tokens": self.max_new_tokens,
            "eos_token_id": sorted(stop_ids) or None,
            "pad_token_id": pad if pad is not None else (min(stop_ids) if stop_ids else None),
        }
        if self.temperature > 0.0:
            updates.update(do_sample=True, temperature=self.temperature)
        else:
            updates.update(do_sample=False, temperature=None, top_p=None, top_k=None)
        config.update(**updates)
        return config

    # -- the model call --------------------------------------------------------------------------

    def render(self, prompt: str, n_images: int) -> str:
        """The chat text of one user turn: ``n_images`` image placeholders, then ``prompt``."""
        if self.chat_template is None:
            system = _DEFAULT_SYSTEM.get(getattr(self.model.config, "model_type", ""))
            return qwen_chat_text(prompt, n_images, system)
        content = [{"type": "image"}] * n_images + [{"type": "text", "text": prompt}]
        return self.tokenizer.apply_chat_template(
            [{"role": "user", "content": content}],
            chat_template=self.chat_template,
            tokenize=False,
            add_generation_prompt=True,
        )

    def model_inputs(self, prompt: str, images: Sequence[Image.Image]) -> dict[str, Any]:
        """Token ids, attention mask, image token types, pixel patches and grids of one turn."""
        text = self.render(prompt, len(images))
        inputs: dict[str, Any] = {}
        if images:
            rgb = [image.convert("RGB") for image in images]
            vision = self.image_processor(images=rgb, return_tensors="pt")
            inputs["pixel_values"] = vision["pixel_values"]
            inputs["image_grid_thw"] = vision["image_grid_thw"]
            text = self._expand_image_pads(text, vision["image_grid_thw"])
        encoded = self.tokenizer(text, return_tensors="pt", add_special_tokens=False)
        inputs["input_ids"] = encoded["input_ids"]
        inputs["attention_mask"] = encoded["attention_mask"]
        if self._accepts_mm_token_types:  # 1 at image tokens: where the 3D rotary positions go
            image_tokens = encoded["input_ids"] == self.model.config.image_token_id
            inputs["mm_token_type_ids"] = image_tokens.to(encoded["input_ids"].dtype)
        return {name: value.to(self.model.device) for name, value in inputs.items()}

    def _expand_image_pads(self, text: str, image_grid_thw: Any) -> str:
        """Image k's one placeholder becomes grid_t * grid_h * grid_w / merge_size**2 of them."""
        pieces = text.split(IMAGE_PAD)
        if len(pieces) != len(image_grid_thw) + 1:
            raise ValueError(
                f"the chat template placed {len(pieces) - 1} {IMAGE_PAD} for {len(image_grid_thw)} images"
            )
        counts = (image_grid_thw.prod(dim=-1) // self.image_processor.merge_size**2).tolist()
        return pieces[0] + "".join(IMAGE_PAD * n + piece for n, piece in zip(counts, pieces[1:], strict=True))

    def complete(self, prompt: str, images: Sequence[Image.Image], *, json_object: bool) -> ModelReply:
        """One chat turn: the images, then the prompt; greedy at temperature 0."""
        inputs = self.model_inputs(prompt, images)
        n_prompt = int(inputs["input_ids"].shape[1])
        with self._torch.inference_mode():
            output = self.model.generate(**inputs, generation_config=self.generation_config)
        new_tokens = output[0, n_prompt:]
        text = self.tokenizer.decode(new_tokens, skip_special_tokens=True)
        return ModelReply(
            text=text.strip(), prompt_tokens=n_prompt, completion_tokens=int(new_tokens.numel())
        )
