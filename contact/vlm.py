"""Vision-language proposer: Qwen3-VL-8B-Instruct through `transformers`.

Optional: `pip install transformers==5.23.0 torch==2.13.0`. Weights are never
downloaded at run time: `proposals.vlm.model` is a local folder or a hub id that
is already in the local Hugging Face cache (`local_files_only=True`).

The four rendered views go in one user turn, each introduced by its name, then
the prompt (the paper's content: JSON only, 2-4 grasp intents, simple part names
consistent across views, no box where the part is not visible, the JSON format).
Decoding: temperature 0.2, repetition penalty 1.1, at most 3000 new tokens.
Qwen3-VL grounds boxes in a 0..1000 frame per image (`box_coords:
"relative1000"`); they are converted to pixels before the usual post-processing.

The text is built in Qwen's chat format directly and images go through the image
processor alone (no `AutoProcessor`, whose video processor needs torchvision).
"""

from __future__ import annotations

import os
import pathlib
from typing import Any, Mapping, Sequence

import numpy as np

from second_grasp_jax.contact import camera, proposals

PROMPT = """You see four views of one object, rendered from the front, back, left and right.
Propose between 2 and 4 grasp intents: distinct parts of the object that a robot hand could grasp (for example handle, body, base, neck, cap, head, rim, blade).
Rules:
- Use short, simple part names (one or two words, lower case), the same name for the same part in every view.
- Each intent is one part. Do not list the same part twice.
- For each view, say whether the part is visible. Give a bounding box only for views where the part is visible; never give a box for a view where it is hidden.
- Boxes are [x0, y0, x1, y1] in a 0-1000 coordinate frame of that image (x to the right, y down), tight around the visible part.
- confidence is a number between 0 and 1: how sure you are that the part exists and that the boxes contain it.
- Answer with JSON only, no other text, in exactly this format:
{"intents": [{"part": "handle", "description": "short description of where to grasp", "confidence": 0.9,
  "visibility": {"front": true, "back": true, "left": false, "right": true},
  "boxes": {"front": [x0, y0, x1, y1], "back": [x0, y0, x1, y1], "right": [x0, y0, x1, y1]}}]}"""

_IMAGE = "<|vision_start|><|image_pad|><|vision_end|>"


def chat_text(prompt: str = PROMPT,
              view_names: Sequence[str] = camera.VIEW_NAMES) -> str:
  """The Qwen chat-format text: one user turn with every view, then the prompt."""
  images = "".join(f"{name} view: {_IMAGE}\n" for name in view_names)
  return (f"<|im_start|>user\n{images}{prompt}<|im_end|>\n"
          "<|im_start|>assistant\n")


def _need_transformers():
  try:
    import torch  # noqa: F401
    import transformers  # noqa: F401
  except ImportError as e:
    raise ValueError("the vlm proposer needs the optional packages: pip install "
                     f"transformers==5.23.0 torch==2.13.0 ({e})") from None


def _image_processor_class():
  try:  # without torchvision, the PIL processor is the one that works
    from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import (
        Qwen2VLImageProcessorPil)
    return Qwen2VLImageProcessorPil
  except ImportError:
    from transformers import Qwen2VLImageProcessor
    return Qwen2VLImageProcessor


def load_qwen3vl(model: str, device: str = "auto", dtype: str = "auto"):
  """Loads (model, tokenizer, image_processor) from local files only.

  Raises:
    ValueError: naming the model and how to get it when the weights are absent.
  """
  _need_transformers()
  import torch
  from transformers import AutoTokenizer, Qwen3VLForConditionalGeneration
  source = str(pathlib.Path(model).expanduser()) if os.path.isdir(
      os.path.expanduser(model)) else model
  try:
    tokenizer = AutoTokenizer.from_pretrained(source, local_files_only=True)
    image_processor = _image_processor_class().from_pretrained(
        source, local_files_only=True)
    torch_dtype = {"auto": "auto", "bfloat16": torch.bfloat16,
                   "float16": torch.float16, "float32": torch.float32}[dtype]
    net = Qwen3VLForConditionalGeneration.from_pretrained(
        source, local_files_only=True, dtype=torch_dtype)
  except (OSError, ValueError) as e:
    raise ValueError(
        f"Qwen3-VL weights {model!r} are not available locally ({type(e).__name__}: "
        f"{str(e).splitlines()[0][:200]}). Nothing is downloaded at run time: fetch "
        "them once yourself (e.g. `huggingface-cli download "
        "Qwen/Qwen3-VL-8B-Instruct`) or set proposals.vlm.model=/local/path "
        "(contact.proposals.vlm.model in a pipeline config), or use the offline "
        "proposer (proposals.backend=geometric).") from None
  if device == "auto":
    device = "cuda" if torch.cuda.is_available() else "cpu"
  return net.to(device).eval(), tokenizer, image_processor


def tiny_random_backend(seed: int = 0):
  """(model, tokenizer, image_processor): a randomly initialised Qwen3-VL of a
  few thousand parameters with a byte-level tokenizer, for tests and smoke runs
  (its answers are garbage, which exercises the malformed-answer path)."""
  _need_transformers()
  import torch
  from tokenizers import Tokenizer, decoders, models, pre_tokenizers
  from transformers import (PreTrainedTokenizerFast, Qwen3VLConfig,
                            Qwen3VLForConditionalGeneration)
  alphabet = sorted(pre_tokenizers.ByteLevel.alphabet())
  tok = Tokenizer(models.BPE(vocab={c: i for i, c in enumerate(alphabet)}, merges=[]))
  tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
  tok.decoder = decoders.ByteLevel()
  specials = ["<|endoftext|>", "<|im_start|>", "<|im_end|>", "<|vision_start|>",
              "<|vision_end|>", "<|image_pad|>", "<|video_pad|>"]
  tok.add_special_tokens(specials)
  tokenizer = PreTrainedTokenizerFast(tokenizer_object=tok, eos_token="<|im_end|>",
                                      pad_token="<|endoftext|>")
  ids = {s: tokenizer.convert_tokens_to_ids(s) for s in specials}
  config = Qwen3VLConfig(
      text_config=dict(vocab_size=len(tokenizer), hidden_size=32,
                       intermediate_size=64, num_hidden_layers=1,
                       num_attention_heads=2, num_key_value_heads=1, head_dim=16,
                       max_position_embeddings=4096,
                       rope_parameters={"rope_type": "default", "rope_theta": 1e4,
                                        "mrope_section": [2, 3, 3],
                                        "mrope_interleaved": True}),
      vision_config=dict(depth=1, hidden_size=32, intermediate_size=64, num_heads=2,
                         out_hidden_size=32, patch_size=16, spatial_merge_size=2,
                         temporal_patch_size=2, num_position_embeddings=64,
                         deepstack_visual_indexes=[0]),
      image_token_id=ids["<|image_pad|>"], video_token_id=ids["<|video_pad|>"],
      vision_start_token_id=ids["<|vision_start|>"],
      vision_end_token_id=ids["<|vision_end|>"])
  torch.manual_seed(seed)
  model = Qwen3VLForConditionalGeneration(config).eval()
  image_processor = _image_processor_class()(
      patch_size=16, merge_size=2, temporal_patch_size=2, min_pixels=32 * 32,
      max_pixels=64 * 64)
  return model, tokenizer, image_processor


def _scale_boxes(data: Mapping, width: int, height: int, coords: str) -> dict:
  """Converts every numeric 4-box of the parsed answer to pixels (in place copy)."""
  if coords == "pixels":
    return dict(data)
  if coords not in ("relative1000", "relative1"):
    raise ValueError(f"vlm box_coords must be relative1000, relative1 or pixels; "
                     f"got {coords!r}")
  scale = 1000.0 if coords == "relative1000" else 1.0

  def conv(box):
    if (isinstance(box, (list, tuple)) and len(box) == 4 and
        all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in box)):
      return [box[0] * width / scale, box[1] * height / scale,
              box[2] * width / scale, box[3] * height / scale]
    return box

  out = dict(data)
  intents = out.get("intents")
  if isinstance(intents, list):
    new = []
    for intent in intents:
      if isinstance(intent, Mapping) and isinstance(intent.get("boxes"), Mapping):
        intent = dict(intent, boxes={k: conv(v) for k, v in intent["boxes"].items()})
      new.append(intent)
    out["intents"] = new
  return out


class VlmProposer(proposals.Proposer):
  """Qwen3-VL over the four RGB views; pass `model`, `tokenizer` and
  `image_processor` to reuse loaded ones (or `tiny_random_backend()`)."""

  name = "vlm"

  def __init__(self, cfg=None, model: Any = None, tokenizer: Any = None,
               image_processor: Any = None):
    super().__init__(cfg)
    v = self.cfg.vlm
    if model is None:
      model, tokenizer, image_processor = load_qwen3vl(v.model, v.device, v.dtype)
    self.model, self.tokenizer, self.image_processor = model, tokenizer, image_processor
    self.last_answer: str | None = None

  def _inputs(self, rgb: np.ndarray):
    from PIL import Image
    images = [Image.fromarray(np.asarray(im, np.uint8)) for im in rgb]
    processed = self.image_processor(images=images, return_tensors="pt")
    grid = processed["image_grid_thw"]
    merge = int(getattr(self.image_processor, "merge_size", 2))
    n_tokens = (grid.prod(-1) // (merge * merge)).tolist()
    pieces = chat_text().split("<|image_pad|>")
    if len(pieces) - 1 != len(n_tokens):
      raise ValueError(f"{len(n_tokens)} images for {len(pieces) - 1} image slots")
    text = pieces[0] + "".join("<|image_pad|>" * n + p
                               for n, p in zip(n_tokens, pieces[1:]))
    enc = self.tokenizer([text], return_tensors="pt")
    device = next(self.model.parameters()).device
    out = {k: v.to(device) for k, v in enc.items()}
    out["pixel_values"] = processed["pixel_values"].to(device, self.model.dtype)
    out["image_grid_thw"] = grid.to(device)
    return out

  def generate(self, rgb: np.ndarray) -> str:
    """The model's raw answer for (I, H, W, 3) uint8 views."""
    import torch
    v = self.cfg.vlm
    inputs = self._inputs(rgb)
    torch.manual_seed(v.seed)  # sampling at temperature 0.2: seeded, repeatable
    with torch.no_grad():
      out = self.model.generate(
          **inputs, do_sample=v.temperature > 0, temperature=v.temperature,
          repetition_penalty=v.repetition_penalty, max_new_tokens=v.max_new_tokens,
          pad_token_id=self.tokenizer.pad_token_id)
    new_tokens = out[0, inputs["input_ids"].shape[1]:]
    return self.tokenizer.decode(new_tokens, skip_special_tokens=True)

  def answer_to_raw(self, answer: str, width: int, height: int) -> Any:
    """Parsed answer with boxes in pixels, or the text when it holds no JSON
    (post-processing then warns and yields no intents)."""
    try:
      data = proposals.extract_json(answer)
    except proposals.ProposalError:
      return answer
    return _scale_boxes(data, width, height, self.cfg.vlm.box_coords)

  def propose_raw(self, object_id, views, mesh=None):
    rgb = np.asarray(views["rgb"])
    self.last_answer = self.generate(rgb)
    return self.answer_to_raw(self.last_answer, rgb.shape[2], rgb.shape[1])
