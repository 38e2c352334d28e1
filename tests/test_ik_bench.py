"""ik.bench: merging a GPU host's --throughput-only figures into the full table."""

import json
import pathlib

import pytest

from second_grasp_jax.ik import bench


def _quick(gpu=40000.0):
  return {"device": "gpu: H100", "cpu": "host CPU", "jax": "0.11.2",
          "gpu_poses_per_s_12": gpu, "gpu_batch": 65536, "gpu_device": "H100",
          "gpu_speedup_vs_mink": 400.0, "cpu_poses_per_s_12": 5000.0,
          "cpu_batch": 4096, "mink": {"s_per_pose": 0.01, "rows": 30},
          "ours_residual_mm": 0.2, "ours_residual_mm_median": 0.0,
          "cpu_speedup_vs_mink": 50.0}


def _full():
  return {"device": "cpu: cpu", "cpu_poses_per_s_12": 1800.0, "gpu_poses_per_s_12": None,
          "mink": {"s_per_pose": 0.005}, "shadow": {"12": {"cov5": 4.8}}}


def test_merge_keeps_the_full_tables_figures_and_its_own_mink_ratio():
  full = _full()
  merged = bench.merge_throughput(full, _quick())
  assert merged["cpu_poses_per_s_12"] == 1800.0       # the full table's own
  assert merged["mink"] == {"s_per_pose": 0.005}
  assert merged["shadow"] == {"12": {"cov5": 4.8}}
  assert merged["gpu_poses_per_s_12"] == 40000.0
  # against the table's mink (0.005 s/pose), not the host's (0.01)
  assert merged["gpu_speedup_vs_mink"] == pytest.approx(200.0)
  assert merged["gpu_host"]["gpu_speedup_vs_mink"] == 400.0
  assert merged["gpu_host"]["cpu_poses_per_s_12"] == 5000.0
  assert merged["gpu_host"]["mink"]["rows"] == 30
  assert full["gpu_poses_per_s_12"] is None           # input left alone


def test_merge_of_a_run_without_gpu_changes_nothing():
  full = _full() | {"gpu_poses_per_s_12": 1.0e5, "gpu_speedup_vs_mink": 500.0}
  assert bench.merge_throughput(full, _quick(gpu=None)) == full


def test_write_handles_a_table_with_and_without_the_gpu_host(tmp_path):
  full = json.loads((pathlib.Path(__file__).parents[1] / "docs/results/ik.json").read_text())
  for table in (full, {k: v for k, v in full.items()
                       if k not in ("gpu_host", "second_object_set")}):
    bench._write(table, tmp_path / "ik.json", tmp_path / "ik.md")
    text = (tmp_path / "ik.md").read_text()
    assert "| shadow | 12 |" in text and ("GPU host" in text) == ("gpu_host" in table)
