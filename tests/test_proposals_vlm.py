"""VLM proposer: canned answers through the box conversion + post-processing, and
a tiny randomly initialised Qwen3-VL end to end (torch import makes this the
slowest proposals test, a few seconds)."""

import json

import numpy as np
import pytest

from second_grasp_jax import config as config_lib
from second_grasp_jax.contact import proposals

pytest.importorskip("transformers")
from second_grasp_jax.contact import vlm  # noqa: E402

SIZE = 64
GOOD = {"intents": [
    {"part": "Handle", "description": "side handle", "confidence": 0.8,
     "visibility": {"front": True, "back": True, "left": False, "right": True},
     "boxes": {"front": [500, 250, 750, 750], "back": [250, 250, 500, 750],
               "right": [300, 200, 700, 800]}},
    {"part": "body", "description": "cup", "confidence": 0.6,
     "visibility": {"front": True},
     "boxes": {"front": [100, 100, 600, 900], "left": [0, 0, 1000, 1000]}}]}


class CannedVlm(vlm.VlmProposer):
  """The real proposer with `generate` replaced by a canned answer."""

  def __init__(self, cfg, answer):
    proposals.Proposer.__init__(self, cfg)
    self.answer = answer

  def generate(self, rgb):
    return self.answer


@pytest.fixture(scope="module")
def views():
  rng = np.random.default_rng(0)
  depth = np.zeros((4, SIZE, SIZE), np.float32)
  depth[:, 10:54, 10:54] = 0.3
  return {"rgb": rng.integers(0, 255, (4, SIZE, SIZE, 3), dtype=np.uint8),
          "depth": depth}


@pytest.mark.parametrize("wrap", [
    json.dumps, lambda d: "```json\n" + json.dumps(d) + "\n```",
    lambda d: "Of course. " + json.dumps(d, indent=1) + " Let me know!"])
def test_canned_answers_are_scaled_to_pixels(views, wrap):
  out = CannedVlm(proposals.default_config(), wrap(GOOD)).propose("mug_1", views)
  handle, body = out["intents"]
  assert handle["part"] == "handle" and out["backend"] == "vlm"
  assert handle["boxes"]["front"] == pytest.approx([32.0, 16.0, 48.0, 48.0])
  assert body["boxes"]["left"] == [0.0, 0.0, 64.0, 64.0]
  assert body["visibility"]["left"]  # flag missing: taken from the box


def test_broken_answer_is_warned_not_raised(views, capsys):
  out = CannedVlm(proposals.default_config(), '{"intents": [{"part": "han').propose(
      "mug_2", views)
  assert out["intents"] == []
  assert "mug_2" in capsys.readouterr().err


def test_prompt_has_the_paper_rules():
  text = vlm.chat_text()
  assert text.count("<|image_pad|>") == 4
  for phrase in ("JSON only", "between 2 and 4", "same name", "never give a box",
                 '"visibility"', '"boxes"', '"confidence"'):
    assert phrase in text


def test_missing_weights_give_a_clear_error(tmp_path):
  with pytest.raises(ValueError, match="not available locally"):
    vlm.load_qwen3vl(str(tmp_path / "no_such_model"))


def test_tiny_random_model_end_to_end(views, capsys):
  model, tokenizer, image_processor = vlm.tiny_random_backend(seed=0)
  cfg = config_lib.apply_overrides(proposals.default_config(),
                                   {"backend": "vlm", "vlm.max_new_tokens": 12})
  prop = vlm.VlmProposer(cfg, model, tokenizer, image_processor)
  out = prop.propose("tiny_0", views)
  assert isinstance(prop.last_answer, str)
  assert out["intents"] == [] and out["warnings"]  # garbage is malformed output
  again = prop.propose("tiny_0", views)
  assert prop.last_answer == prop.generate(views["rgb"])  # seeded sampling
  assert again["intents"] == []
  assert "tiny_0" in capsys.readouterr().err
