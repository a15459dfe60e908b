"""The cluster path: the same jobs dispatched as Ray tasks (skipped when Ray is not installed)."""

import pytest

ray = pytest.importorskip("ray")

from macph.experiments.protocols import PROTOCOLS  # noqa: E402
from macph.experiments.records import load_record  # noqa: E402
from macph.experiments.runner import job_specs, run_jobs  # noqa: E402


def test_jobs_run_as_ray_tasks(tmp_path):
    ray.init(num_cpus=2, include_dashboard=False, ignore_reinit_error=True, log_to_driver=False)
    try:
        specs = job_specs(PROTOCOLS["table3"], tmp_path, scale=0.002, runs=1, progress=False)[:2]
        results = run_jobs(specs, use_ray=True)
        assert [s for _, s in results] == ["done", "done"]
        for d, _ in results:
            assert load_record(d).returns.shape == (1, 60)
    finally:
        ray.shutdown()
