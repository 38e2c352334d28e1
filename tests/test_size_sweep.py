"""scripts/size_sweep.py: conditions, the sizes as evaluated, one table row."""
import importlib.util
import pathlib

import numpy as np
import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "size_sweep.py"
_spec = importlib.util.spec_from_file_location("size_sweep", _PATH)
size_sweep = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(size_sweep)


def test_parse_condition():
  assert size_sweep.parse_condition("0.15") == (0.15, 1.0)
  assert size_sweep.parse_condition("0:0.5") == (0.0, 0.5)
  for bad in ("-0.1", "0.15:0", "big"):
    with pytest.raises(ValueError):
      size_sweep.parse_condition(bad)


def test_as_evaluated_scales_only_larger_objects_at_constant_density():
  sizes = [(0.10, 0.2), (0.20, 1.6)]
  hd, mass = size_sweep.as_evaluated(sizes, 0.15, 2.0)
  np.testing.assert_allclose(hd, [0.10, 0.15])
  np.testing.assert_allclose(mass, [0.4, 1.6 * 0.75 ** 3 * 2.0])
  hd, mass = size_sweep.as_evaluated(sizes, 0.0, 1.0)  # 0: as made
  np.testing.assert_allclose(hd, [0.10, 0.20])
  np.testing.assert_allclose(mass, [0.2, 1.6])


def test_table_row_reads_an_eval_split():
  split = {"overall": {"episodes": 8, "gsr": {"value": 0.5, "ci": [0.2, 0.8]},
                       "isr": {"value": 0.25}, "outcomes": {"not_lifted": 0.375}},
           "intent_parts": {"kettle:body": {"gsr": 0.75}, "kettle:lid": {"gsr": 0.25}}}
  line, rec = size_sweep.table_row("0.15_m2", split, [(0.2, 1.0)], 0.15, 2.0,
                                   ["body", "handle", "lid"])
  assert line == ("| 0.15:2 | 0.15-0.15 | 0.844-0.844 | 8 | 50.0 [20.0, 80.0] | "
                  "37.5 | 25.0 | 75.0 / - / 25.0 |")
  assert rec["gsr_by_part"] == {"body": 0.75, "handle": None, "lid": 0.25}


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
