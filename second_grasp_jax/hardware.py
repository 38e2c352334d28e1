"""What the benchmarks and reports say they ran on."""

from __future__ import annotations

import os
import platform


def cpu_model() -> str:
  """The CPU's model name (`/proc/cpuinfo`), else what `platform` knows."""
  try:
    with open("/proc/cpuinfo", encoding="utf-8") as f:
      for line in f:
        if line.startswith("model name"):
          return line.split(":", 1)[1].strip()
  except OSError:
    pass
  return platform.processor() or platform.machine() or "unknown"


def cpu_description() -> str:
  """`CPU: <model> (<n> cores)`."""
  return f"CPU: {cpu_model()} ({os.cpu_count()} cores)"
