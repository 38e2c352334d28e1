"""scripts/size_sweep.py: conditions, the sizes as evaluated, table rows, pooling."""
import importlib.util
import pathlib

import numpy as np
import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "size_sweep.py"
_spec = importlib.util.spec_from_file_location("size_sweep", _PATH)
size_sweep = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(size_sweep)


def test_parse_condition():
  C = size_sweep.Condition
  assert size_sweep.parse_condition("0.15") == C(0.15, 1.0, False)
  assert size_sweep.parse_condition("0:0.5") == C(0.0, 0.5, False)
  fit = size_sweep.parse_condition("=0.06:2")
  assert fit == C(0.06, 2.0, True)
  assert (fit.label, fit.tag) == ("=0.06:2", "fit0.06_m2")
  assert C(0.15).tag == "0.15" and C(0.15, 2.0).tag == "0.15_m2"
  for bad in ("-0.1", "0.15:0", "big", "=0", "=-0.1"):
    with pytest.raises(ValueError):
      size_sweep.parse_condition(bad)


def test_as_evaluated_scales_only_larger_objects_at_constant_density():
  C = size_sweep.Condition
  sizes = [(0.10, 0.2), (0.20, 1.6)]
  hd, mass = size_sweep.as_evaluated(sizes, C(0.15, 2.0))
  np.testing.assert_allclose(hd, [0.10, 0.15])
  np.testing.assert_allclose(mass, [0.4, 1.6 * 0.75 ** 3 * 2.0])
  hd, mass = size_sweep.as_evaluated(sizes, C(0.0))  # 0: as made
  np.testing.assert_allclose(hd, [0.10, 0.20])
  np.testing.assert_allclose(mass, [0.2, 1.6])
  hd, mass = size_sweep.as_evaluated(sizes, C(0.15, 1.0, True))  # fit: up and down
  np.testing.assert_allclose(hd, [0.15, 0.15])
  np.testing.assert_allclose(mass, [0.2 * 1.5 ** 3, 1.6 * 0.75 ** 3])


def test_table_row_reads_an_eval_split():
  split = {"overall": {"episodes": 8, "gsr": {"value": 0.5, "ci": [0.2, 0.8]},
                       "isr": {"value": 0.25}, "outcomes": {"not_lifted": 0.375}},
           "intent_parts": {"kettle:body": {"gsr": 0.75, "episodes": 4},
                            "kettle:lid": {"gsr": 0.25, "episodes": 4}}}
  line, rec = size_sweep.table_row(size_sweep.Condition(0.15, 2.0), split, [(0.2, 1.0)],
                                   ["body", "handle", "lid"])
  assert line == ("| 0.15:2 | 0.15-0.15 | 0.844-0.844 | 8 | 50.0 [20.0, 80.0] | "
                  "37.5 | 25.0 | 75.0 / - / 25.0 |")
  assert rec["gsr_by_part"] == {"body": 0.75, "handle": None, "lid": 0.25}
  assert (rec["max_extent"], rec["fit_extent"]) == (0.15, 0.0)


def test_part_rates_pool_one_part_over_categories():
  got = size_sweep.part_rates({"mug:handle": {"gsr": 1.0, "episodes": 6},
                               "kettle:handle": {"gsr": 0.0, "episodes": 2},
                               "kettle:lid": {"gsr": 0.5, "episodes": 2}})
  assert got == {"handle": 0.75, "lid": 0.5}


def test_pooled_counts_episodes_across_sizes_and_categories():
  from second_grasp_jax.train import metrics
  def split(n, gsr, isr, cats):
    rec = lambda n, g, i: {"episodes": n, "gsr": {"value": g}, "isr": {"value": i}}
    return {"overall": rec(n, gsr, isr),
            "per_category": {c: rec(*v) for c, v in cats.items()}}
  a = split(10, 0.9, 0.5, {"kettle": (4, 0.75, 0.25), "spatula": (6, 1.0, 2 / 3)})
  b = split(30, 0.5, 0.1, {"kettle": (30, 0.5, 0.1)})
  got = size_sweep.pooled([a["overall"], b["overall"]])
  assert got["episodes"] == 40 and got["gsr"] == pytest.approx(24 / 40)
  assert got["isr"] == pytest.approx(8 / 40)
  np.testing.assert_allclose(got["gsr_ci"], metrics.wilson_interval(24, 40))
  lines, recs = size_sweep.category_table([a, b])
  assert recs["kettle"]["episodes"] == 34
  assert recs["kettle"]["gsr"] == pytest.approx(18 / 34)
  assert recs["spatula"]["episodes"] == 6 and recs["spatula"]["gsr"] == 1.0
  assert lines[2].startswith("| kettle | 34 | 52.9 [")
  assert size_sweep.pooled_line(got, 2).startswith("| pooled | - | - | 40 | 60.0 [")


def test_object_sizes_leaves_out_an_unreadable_object(tmp_path, capsys):
  def write(name, record, collision=None):
    d = tmp_path / "objects" / name
    d.mkdir(parents=True)
    (d / "record.json").write_text(record)
    if collision is not None:
      np.savez(d / "collision.npz", **collision)
  verts = np.array([[[0.0, 0.0, 0.0], [0.3, 0.4, 0.0], [9.0, 9.0, 9.0]]])
  write("kettle_0000", '{"category": "kettle", "split": "test_unseen", "mass": 1.5}',
        {"piece_verts": verts, "piece_nverts": np.array([2])})
  write("kettle_0001", '{"category": "kettle", "split": "test_unseen", "mass": 1.0}')
  write("kettle_0002", "{not json")
  write("mug_0000", '{"category": "mug", "split": "test_unseen", "mass": 0.1}')
  sizes = size_sweep.object_sizes(tmp_path, "kettle", "test_unseen")
  np.testing.assert_allclose(sizes, [(0.25, 1.5)])  # padding vertex unused
  err = capsys.readouterr().err
  assert "kettle_0001" in err and "kettle_0002" in err and "mug_0000" not in err


def test_collate_only_pools_the_paper_sizes(tmp_path, monkeypatch):
  import gzip
  import json
  rec = lambda n, g, i: {"episodes": n, "gsr": {"value": g, "ci": [0.0, 1.0]},
                         "isr": {"value": i}, "outcomes": {"not_lifted": 1 - g}}
  for x, g in zip(size_sweep.PAPER_EXTENTS, (1.0, 1.0, 1.0, 0.5, 0.0)):
    d = tmp_path / size_sweep.Condition(x, 1.0, True).tag
    d.mkdir()
    split = {"overall": rec(4, g, g / 2), "per_category": {"can": rec(4, g, g / 2)},
             "intent_parts": {"can:body": {"gsr": g, "episodes": 4}}}
    text = json.dumps({"splits": {"train": split}})
    if x == 0.15:  # stored gzipped, as under docs/results/
      with gzip.open(d / "eval.json.gz", "wt") as f:
        f.write(text)
    else:
      (d / "eval.json").write_text(text)
  # "=0.06" beside --paper is one condition, not a sixth size
  monkeypatch.setattr("sys.argv", ["size_sweep.py", "--run", str(tmp_path), "--policy", "P",
                                   "--out", str(tmp_path), "--paper", "--conditions", "=0.06",
                                   "--split", "train", "--collate-only"])
  assert size_sweep.main() == 0
  out = json.loads((tmp_path / "size_sweep.json").read_text())
  table = out["splits"]["train"]
  assert [r["condition"] for r in table["rows"]] == [
      "fit0.06", "fit0.08", "fit0.1", "fit0.12", "fit0.15"]
  assert table["pooled"]["episodes"] == 20
  assert table["pooled"]["gsr"] == pytest.approx(14 / 20)
  assert table["pooled_per_category"]["can"]["isr"] == pytest.approx(7 / 20)
  md = (tmp_path / "size_sweep.md").read_text()
  assert "| pooled | - | - | 20 | 70.0 [" in md and "| can | 20 | 70.0 [" in md
