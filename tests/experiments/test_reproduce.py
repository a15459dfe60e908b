"""`macph reproduce` on a tiny scale: trains, reports, and a second call trains nothing."""

import json

from typer.testing import CliRunner

from macph.cli import app
from macph.experiments.protocols import PROTOCOLS
from macph.experiments.runner import scaled_overrides

runner = CliRunner()


def test_scaled_overrides_shrink_protocol_consistently():
    proto = PROTOCOLS["table4"]
    over = scaled_overrides(proto.jobs[0], proto, scale=0.01, runs=3)
    assert over["episodes"] == 800 and over["change_points"] == [400, 600]
    assert over["eval_every"] == 5 and over["runs"] == 3
    assert over["learning_starts"] == 1024  # never below one batch
    full = scaled_overrides(proto.jobs[0], proto, scale=1.0, runs=5)
    assert full["episodes"] == 80_000 and full["change_points"] == [40_000, 60_000] and "learning_starts" not in full


def test_reproduce_tiny_then_second_call_skips(tmp_path):
    args = ["reproduce", "table4", "--scale", "0.002", "--runs", "1", "--out", str(tmp_path), "--no-progress"]
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    report = tmp_path / "table4" / "report" / "report.md"
    assert report.exists()
    text = report.read_text()
    for name in ("DDPG", "MADDPG", "MATD3", "MACPH"):
        assert name in text
    assert list((tmp_path / "table4" / "report").glob("*.png"))
    proto = json.loads((tmp_path / "table4" / "protocol.json").read_text())
    assert {j["status"] for j in proto["jobs"]} == {"done"}
    mtimes = {p: p.stat().st_mtime_ns for p in (tmp_path / "table4").rglob("checkpoint.pt")}
    second = runner.invoke(app, args)
    assert second.exit_code == 0, second.output
    proto = json.loads((tmp_path / "table4" / "protocol.json").read_text())
    assert {j["status"] for j in proto["jobs"]} == {"skipped"}
    assert mtimes == {p: p.stat().st_mtime_ns for p in (tmp_path / "table4").rglob("checkpoint.pt")}


def test_reproduce_refuses_a_different_scale_in_the_same_folder(tmp_path):
    args = ["reproduce", "table3", "--runs", "1", "--out", str(tmp_path), "--no-progress", "--only", "macph"]
    assert runner.invoke(app, [*args, "--scale", "0.002"]).exit_code == 0
    res = runner.invoke(app, [*args, "--scale", "0.003"])
    assert res.exit_code == 2 and "different config" in res.output


def test_reproduce_only_trains_the_named_jobs_and_refuses_unknown_names(tmp_path):
    args = ["reproduce", "table5", "--scale", "0.002", "--runs", "1", "--out", str(tmp_path), "--no-progress"]
    res = runner.invoke(app, [*args, "--only", "macph,communication-ns-maddpg"])
    assert res.exit_code == 0, res.output
    trained = sorted(p.name for p in (tmp_path / "table5").iterdir() if (p / "meta.json").exists())
    assert trained == ["communication-ns-macph", "communication-ns-maddpg"]
    proto = json.loads((tmp_path / "table5" / "protocol.json").read_text())
    status = {j["run_dir"].rsplit("/", 1)[-1]: j["status"] for j in proto["jobs"]}
    assert status == {
        "communication-ns-ddpg": "new",
        "communication-ns-maddpg": "done",
        "communication-ns-matd3": "new",
        "communication-ns-macph": "done",
    }
    # a later --only call's report still shows the jobs an earlier call trained
    again = runner.invoke(app, [*args, "--only", "ddpg"])
    assert again.exit_code == 0, again.output
    text = (tmp_path / "table5" / "report" / "report.md").read_text()
    assert all(name in text for name in ("| DDPG", "| MADDPG", "| MACPH"))
    bad = runner.invoke(app, [*args, "--only", "macph,qmix"])
    assert bad.exit_code == 2 and "qmix" in bad.output and "not a preset or job" in bad.output
    rest = runner.invoke(app, args)  # the full target trains the other two and skips these
    assert rest.exit_code == 0, rest.output
    statuses = {
        j["run_dir"].rsplit("/", 1)[-1]: j["status"]
        for j in json.loads((tmp_path / "table5" / "protocol.json").read_text())["jobs"]
    }
    assert statuses["communication-ns-macph"] == "skipped" and statuses["communication-ns-matd3"] == "done"


def _locked(proto_dir) -> bool:
    """Whether another open file description holds the folder's flock (flock is per open file)."""
    import fcntl
    import os

    fd = os.open(proto_dir, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def test_protocol_lock_excludes_a_second_holder_and_is_released(tmp_path):
    from macph.experiments.runner import protocol_lock

    with protocol_lock(tmp_path):
        assert _locked(tmp_path)
    assert not _locked(tmp_path)


def test_reproduce_writes_the_report_and_protocol_record_under_the_protocol_lock(tmp_path, monkeypatch):
    # two lanes of one study finish together: each writes protocol.json and report/ only while holding the lock
    from macph.experiments import runner as runner_mod

    seen = []
    real = runner_mod.write_report_folder

    def spy(records, out, **kw):
        seen.append(_locked(out.parent))
        return real(records, out, **kw)

    monkeypatch.setattr(runner_mod, "write_report_folder", spy)
    args = ["reproduce", "table3", "--runs", "1", "--out", str(tmp_path), "--no-progress", "--only", "macph"]
    res = runner.invoke(app, [*args, "--scale", "0.002"])
    assert res.exit_code == 0, res.output
    assert seen == [True] and not _locked(tmp_path / "table3")
