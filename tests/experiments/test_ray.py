"""The cluster path: the same jobs dispatched as Ray tasks on a real local Ray cluster (Ray is a locked test dependency)."""

import ray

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


def test_ray_address_needs_ray(tmp_path):
    from typer.testing import CliRunner

    from macph.cli import app

    res = CliRunner().invoke(app, ["reproduce", "table3", "--ray-address", "auto", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "--ray-address needs --ray" in res.output
