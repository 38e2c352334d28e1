"""Proposal schema post-processing and malformed model answers."""

import json
import math

import numpy as np
import pytest

from second_grasp_jax.contact import proposals

W = H = 100
GOOD = {"intents": [
    {"part": "Handle", "description": "the side handle", "confidence": 0.9,
     "visibility": {"front": True, "back": True, "left": False, "right": True},
     "boxes": {"front": [60, 20, 80, 70], "back": [20, 20, 40, 70],
               "right": [30, 20, 70, 70]}},
    {"part": "body", "description": "the cup", "confidence": 0.7,
     "visibility": {"front": True, "back": True, "left": True, "right": True},
     "boxes": {"front": [10, 10, 60, 90], "back": [40, 10, 90, 90],
               "left": [25, 10, 75, 90], "right": [25, 10, 75, 90]}},
]}


def post(answer, **kw):
  return proposals.postprocess(answer, W, H, "obj_test", **kw)


def test_good_answer_roundtrip():
  out = post(json.dumps(GOOD))
  assert out["warnings"] == []
  assert [i["part"] for i in out["intents"]] == ["handle", "body"]
  handle = out["intents"][0]
  assert handle["visibility"] == {"front": True, "back": True, "left": False,
                                  "right": True}
  assert handle["boxes"]["front"] == [60, 20, 80, 70]
  np.testing.assert_allclose(proposals.confidences_array(out["intents"]),
                             [[0.9, 0.9, 0, 0.9], [0.7, 0.7, 0.7, 0.7]])
  boxes = proposals.boxes_array(out["intents"])
  assert boxes.shape == (2, 4, 4) and np.isnan(boxes[0, 2]).all()


@pytest.mark.parametrize("wrap", [
    lambda s: "Sure! Here is the JSON you asked for:\n" + s + "\nHope this helps.",
    lambda s: "```json\n" + s + "\n```",
    lambda s: "Answer:\n```\n" + s + "\n```\nThe {curly} bits are fine.",
    lambda s: "<think>I see a mug {maybe}</think> " + s,
])
def test_chatty_and_fenced_answers(wrap):
  out = post(wrap(json.dumps(GOOD)))
  assert [i["part"] for i in out["intents"]] == ["handle", "body"]


@pytest.mark.parametrize("answer", [
    "I cannot help with that.", "", '{"intents": [{"part": "handle", "boxes": {',
    "[1, 2, 3]", '{"foo": 1}', None, 42])
def test_broken_answers_give_no_intents_and_a_warning(answer, capsys):
  out = post(answer)
  assert out["intents"] == [] and out["warnings"]
  assert "obj_test" in capsys.readouterr().err


def test_boxes_are_cleaned():
  answer = {"intents": [{"part": "lid", "confidence": 0.5, "boxes": {
      "front": [-20, 10, 50, 150],          # clipped
      "back": [80, 90, 10, 5],              # swapped corners: sorted
      "left": [10, 10, 10, 60],             # zero area: removed
      "right": [200, 200, 300, 300]}}]}     # outside: removed
  out = post(answer)
  intent = out["intents"][0]
  assert intent["boxes"] == {"front": [0.0, 10.0, 50.0, 100.0],
                             "back": [10.0, 5.0, 80.0, 90.0]}
  assert intent["visibility"] == {"front": True, "back": True, "left": False,
                                  "right": False}
  assert sum("box" in w for w in out["warnings"]) == 3


def test_nan_and_garbage_values():
  text = ('{"intents": [{"part": "cap", "confidence": NaN, "boxes": '
          '{"front": [NaN, 1, 5, 9], "back": [1, 1, 50, 50], "left": "none", '
          '"right": [1, 2, 3]}}, {"part": "", "boxes": {"front": [1, 1, 9, 9]}},'
          ' {"part": "neck", "confidence": "0.3", "boxes": {"front": ["2", 2, 40, 40]}},'
          ' "junk"]}')
  out = post(text)
  parts = {i["part"]: i for i in out["intents"]}
  assert set(parts) == {"cap", "neck"}
  assert parts["cap"]["confidence"] == 0.5  # NaN -> default
  assert list(parts["cap"]["boxes"]) == ["back"]
  assert parts["neck"]["confidence"] == pytest.approx(0.3)
  assert parts["neck"]["boxes"]["front"] == [2.0, 2.0, 40.0, 40.0]
  assert all(math.isfinite(i["confidence"]) for i in out["intents"])


def test_confidence_clipped_and_per_view():
  answer = {"intents": [
      {"part": "a", "confidence": 1.7, "boxes": {"front": [0, 0, 9, 9]}},
      {"part": "b", "confidence": -3, "boxes": {"front": [0, 0, 9, 9]}},
      {"part": "c", "confidence": {"front": 0.2, "back": 2.0},
       "boxes": {"front": [0, 0, 9, 9], "back": [0, 0, 9, 9]}}]}
  out = post(answer)
  conf = proposals.confidences_array(out["intents"])
  np.testing.assert_allclose(conf[:, :2], [[1, 0], [0, 0], [0.2, 1.0]])
  assert out["intents"][2]["confidence"] == 1.0


def test_visibility_follows_boxes():
  answer = {"intents": [{"part": "handle",
                         "visibility": {"front": False, "back": True, "left": "yes"},
                         "boxes": {"front": [0, 0, 20, 20]}}]}
  out = post(answer)
  assert out["intents"][0]["visibility"] == {"front": True, "back": False,
                                             "left": False, "right": False}


def test_names_duplicates_and_limits():
  assert proposals.normalise_name("The Mug's  Handle!") == "mug handle"
  assert proposals.normalise_name("Bottle_Cap") == "bottle cap"
  assert proposals.normalise_name(None) == ""
  box = {"front": [0, 0, 10, 10]}
  many = {"intents": [{"part": p, "confidence": c, "boxes": box} for p, c in
                      [("a", 0.1), ("b", 0.9), ("B", 0.8), ("c", 0.5), ("d", 0.7),
                       ("e", 0.6)]]}
  out = post(many)
  assert [i["part"] for i in out["intents"]] == ["b", "c", "d", "e"]
  one = post({"intents": [{"part": "a", "boxes": box}]})
  assert len(one["intents"]) == 1 and any("only 1" in w for w in one["warnings"])


def test_top_level_list_and_single_intent():
  out = post(json.dumps(GOOD["intents"]))
  assert len(out["intents"]) == 2
  out = post(json.dumps(GOOD["intents"][0]))
  assert [i["part"] for i in out["intents"]] == ["handle"]


def test_json_backend(tmp_path):
  (tmp_path / "mug_0.json").write_text("```json\n" + json.dumps(GOOD) + "\n```")
  cfg = proposals.default_config()
  prop = proposals.JsonProposer(cfg, json_dir=tmp_path)
  views = {"depth": np.zeros((4, H, W), np.float32)}
  out = prop.propose("mug_0", views)
  assert [i["part"] for i in out["intents"]] == ["handle", "body"]
  missing = prop.propose("nope_1", views)
  assert missing["intents"] == [] and "nope_1" in missing["object_id"]
  with pytest.raises(ValueError, match="json_dir"):
    proposals.JsonProposer(cfg)
  with pytest.raises(ValueError, match="backend"):
    bad = proposals.default_config()
    bad.backend = "oracle"
    proposals.make_proposer(bad)
