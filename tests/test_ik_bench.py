"""ik.bench: merging a GPU host's --throughput-only figures into the full table."""

from second_grasp_jax.ik import bench


def _quick():
  return {"device": "gpu: H100", "cpu": "host CPU", "jax": "0.11.2",
          "gpu_poses_per_s_12": 40000.0, "gpu_batch": 65536, "gpu_device": "H100",
          "gpu_speedup_vs_mink": 400.0, "cpu_poses_per_s_12": 5000.0,
          "cpu_batch": 4096, "mink": {"s_per_pose": 0.01, "rows": 30},
          "ours_residual_mm": 0.2, "ours_residual_mm_median": 0.0,
          "cpu_speedup_vs_mink": 50.0}


def test_merge_keeps_the_full_tables_cpu_figures_and_adds_the_gpu_ones():
  full = {"device": "cpu: cpu", "cpu_poses_per_s_12": 1800.0, "gpu_poses_per_s_12": None,
          "mink": {"s_per_pose": 0.0102}, "shadow": {"12": {"cov5": 4.8}}}
  merged = bench.merge_throughput(full, _quick())
  assert merged["cpu_poses_per_s_12"] == 1800.0       # the full table's own
  assert merged["mink"] == {"s_per_pose": 0.0102}
  assert merged["shadow"] == {"12": {"cov5": 4.8}}
  assert merged["gpu_poses_per_s_12"] == 40000.0
  assert merged["gpu_speedup_vs_mink"] == 400.0
  assert merged["gpu_host"]["cpu_poses_per_s_12"] == 5000.0
  assert merged["gpu_host"]["mink"]["rows"] == 30
  assert full["gpu_poses_per_s_12"] is None           # input left alone
