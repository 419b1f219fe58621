"""`refine batch`: a mixed tree with broken files, mirroring, summaries, resume, a killed and a hung worker, Ray."""

from __future__ import annotations

import csv
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLES

from refine.batch import find_tasks
from refine.cli import main
from refine.errors import InputError

GOOD = {"walk_noisy_world.npz": "walk_noisy_world.npz", "dropjump_noisy_rootrel.npz": "dropjump_noisy_rootrel.npz",
        "sub/walk_noisy_cam.npz": "walk_noisy_cam.npz"}
BROKEN = {"truncated.npz": "truncated", "wrong_shape.npz": "shape", "text.npz": "npz"}
QUICK = ["--stages", "contacts,kinematics", "-q"]


def _mixed_tree(root: Path) -> Path:
    """Real samples (one in a subfolder), three broken files and a file no reader takes."""
    for rel, sample in GOOD.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(SAMPLES / sample, root / rel)
    walk = (SAMPLES / "walk_noisy_world.npz").read_bytes()
    (root / "truncated.npz").write_bytes(walk[: len(walk) // 2])
    d = np.load(SAMPLES / "walk_noisy_world.npz")
    np.savez(root / "wrong_shape.npz", joints=d["joints"].reshape(len(d["joints"]), -1),
             joint_names=d["joint_names"], fps=d["fps"])
    (root / "text.npz").write_text("frame,x,y,z\n0,1,2,3\n")
    (root / "notes.txt").write_text("not a pose file")
    return root


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _by_file(doc: dict) -> dict[str, dict]:
    return {f["file"]: f for f in doc["files"]}


@pytest.fixture(scope="module")
def mixed(tmp_path_factory) -> tuple[Path, Path, int]:
    """The mixed tree, batched once by the local engine on 2 workers, with the samples' truths."""
    src = _mixed_tree(tmp_path_factory.mktemp("inputs"))
    out = tmp_path_factory.mktemp("local") / "out"
    code = main(["batch", str(src), "-o", str(out), "--jobs", "2", "--truth-dir", str(SAMPLES), *QUICK])
    return src, out, code


def test_mixed_tree_statuses_messages_and_mirroring(mixed):
    _, out, code = mixed
    assert code == 1
    doc = _summary(out)
    files = _by_file(doc)
    assert set(files) == set(GOOD) | set(BROKEN)  # notes.txt has no reader: not a task
    assert doc["counts"] == {"ok": 3, "failed": 3, "skipped": 0}
    for name, needle in BROKEN.items():
        entry = files[name]
        assert entry["status"] == "failed" and entry["stage"] is None and entry["output"] == ""
        assert needle in entry["error"] and name in entry["error"]
        assert not (out / Path(name).stem).exists()
    for name in GOOD:
        entry = files[name]
        folder = out / Path(name).parent / Path(name).stem
        assert entry["status"] == "ok" and entry["stage"] == "kinematics" and entry["error"] == ""
        assert entry["output"] == str(Path(name).with_suffix("").as_posix())
        assert {p.name for p in folder.iterdir()} == {"result.npz", "metrics.json", "report.html", "done.json"}
        metrics = json.loads((folder / "metrics.json").read_text())
        assert metrics["final_stage"] == "kinematics"
        final = metrics["stages"]["kinematics"]["metrics"]
        assert entry["metrics"] == {k: final.get(k) for k in entry["metrics"]}
        assert entry["metrics"]["w_mpjpe_mm"] > 0  # the truth was found and used
    assert files["sub/walk_noisy_cam.npz"]["truth"] == str(SAMPLES / "walk_truth.npz")
    assert files["dropjump_noisy_rootrel.npz"]["truth"] == str(SAMPLES / "dropjump_truth.npz")


def test_summary_csv_matches_json(mixed):
    _, out, _ = mixed
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    doc = _summary(out)
    assert [r["file"] for r in rows] == [f["file"] for f in doc["files"]] == sorted(GOOD | BROKEN)
    for row, entry in zip(rows, doc["files"], strict=True):
        assert (row["status"], row["stage"] or None, row["error"]) == (entry["status"], entry["stage"], entry["error"])
        for key, value in entry["metrics"].items():
            assert (float(row[key]) if row[key] else None) == pytest.approx(value)


def test_a_failed_stage_is_reported_once_per_file(tmp_path, capfd):
    """The worker's pipeline logs the failed stage and its record brings the message back to the runner, which
    reports it: one line per file, not two."""
    src = tmp_path / "in"
    src.mkdir()
    shutil.copy(SAMPLES / "walk_noisy_world.npz", src / "walk.npz")
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("[dynamics]\nmax_iterations = 1\n")  # IPOPT cannot finish in one iteration
    assert main(["batch", str(src), "-o", str(tmp_path / "out"), "--jobs", "1", "--config", str(cfg), "-q"]) == 1
    err = capfd.readouterr().err
    assert err.count("stage dynamics failed") == 1 and "walk.npz: failed" in err


def test_resume_skips_complete_results_and_force_redoes_them(tmp_path):
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    shutil.copy(SAMPLES / "walk_noisy_world.npz", src)
    (src / "text.npz").write_text("hello")
    args = ["batch", str(src), "-o", str(out), "--stages", "contacts", "-q"]
    assert main(args) == 1
    first = _by_file(_summary(out))
    marker = out / "walk_noisy_world" / "done.json"
    done_at = marker.stat().st_mtime

    assert main(args) == 1  # the failed file is tried again, and fails again
    again = _summary(out)
    files = _by_file(again)
    assert files["walk_noisy_world.npz"]["status"] == "skipped"
    assert files["walk_noisy_world.npz"]["metrics"] == first["walk_noisy_world.npz"]["metrics"]
    assert files["text.npz"]["status"] == "failed"
    assert again["wall_s"] < first["walk_noisy_world.npz"]["seconds"] / 3
    assert marker.stat().st_mtime == done_at

    assert main([*args, "--pattern", "walk*"]) == 0  # all skipped counts as success
    os.utime(src / "walk_noisy_world.npz")  # the input changed after its result: redo it
    assert main([*args, "--pattern", "walk*"]) == 0
    assert _by_file(_summary(out))["walk_noisy_world.npz"]["status"] == "ok"
    assert marker.stat().st_mtime > done_at
    redone_at = marker.stat().st_mtime
    assert main([*args, "--pattern", "walk*", "--force"]) == 0
    assert _by_file(_summary(out))["walk_noisy_world.npz"]["status"] == "ok"
    assert marker.stat().st_mtime > redone_at


def _two_walks(root: Path) -> Path:
    root.mkdir()
    for name in ("walk_noisy_world.npz", "walk_noisy_cam.npz"):
        shutil.copy(SAMPLES / name, root / name)
    return root


def test_a_killed_worker_fails_its_file_and_the_others_go_on(tmp_path, monkeypatch):
    src, out = _two_walks(tmp_path / "in"), tmp_path / "out"
    monkeypatch.setenv("REFINE_BATCH_CRASH_ON", "walk_noisy_cam.npz")
    # one worker: the file after the crash can only run on a fresh one
    assert main(["batch", str(src), "-o", str(out), "--jobs", "1", "--stages", "contacts", "-q"]) == 1
    files = _by_file(_summary(out))
    assert files["walk_noisy_cam.npz"]["status"] == "failed"
    assert files["walk_noisy_cam.npz"]["error"] == "worker crashed (killed by SIGKILL)"
    assert not (out / "walk_noisy_cam" / "done.json").exists()
    assert files["walk_noisy_world.npz"]["status"] == "ok"


def test_a_file_past_the_timeout_is_given_up(tmp_path, monkeypatch):
    src, out = _two_walks(tmp_path / "in"), tmp_path / "out"
    monkeypatch.setenv("REFINE_BATCH_SLEEP_ON", "walk_noisy_world.npz")
    t0 = time.perf_counter()
    assert main(["batch", str(src), "-o", str(out), "--jobs", "2", "--timeout", "4", "--stages", "contacts",
                 "-q"]) == 1
    assert time.perf_counter() - t0 < 20  # the hook sleeps an hour
    files = _by_file(_summary(out))
    assert files["walk_noisy_world.npz"]["status"] == "failed"
    assert files["walk_noisy_world.npz"]["error"] == "timed out after 4 s"
    assert 4 <= files["walk_noisy_world.npz"]["seconds"] < 10
    assert files["walk_noisy_cam.npz"]["status"] == "ok"


def test_bad_arguments_exit_2(tmp_path, capsys):
    assert main(["batch", str(tmp_path / "missing"), "-o", str(tmp_path / "out")]) == 2
    assert "no such directory" in capsys.readouterr().err
    (tmp_path / "notes.txt").write_text("x")
    assert main(["batch", str(tmp_path), "-o", str(tmp_path / "out")]) == 2
    assert "no files" in capsys.readouterr().err
    shutil.copy(SAMPLES / "walk_noisy_world.npz", tmp_path)
    assert main(["batch", str(tmp_path), "-o", str(tmp_path / "out"), "--jobs", "0"]) == 2
    assert "--jobs 0" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert main(["batch", str(tmp_path), "-o", str(tmp_path / "notes.txt")]) == 2  # a file, not a directory
    assert "a file of that name exists" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "x"


def test_tasks_mirror_the_tree_and_leave_the_output_out(tmp_path):
    _mixed_tree(tmp_path)
    (tmp_path / "out" / "walk_noisy_world").mkdir(parents=True)
    shutil.copy(SAMPLES / "walk_noisy_world.npz", tmp_path / "out" / "walk_noisy_world" / "result.npz")
    tasks = find_tasks(tmp_path, tmp_path / "out", truth_dir=SAMPLES)
    assert [t.name for t in tasks] == sorted(GOOD | BROKEN)  # out/ is inside the input tree: left out
    cam = next(t for t in tasks if t.name == "sub/walk_noisy_cam.npz")
    assert cam.outdir == tmp_path / "out" / "sub" / "walk_noisy_cam"
    assert cam.truth == SAMPLES / "walk_truth.npz"
    shutil.copy(SAMPLES / "walk_noisy_cam.npz", tmp_path / "walk_noisy_world.json")
    with pytest.raises(InputError, match="share the result folder"):
        find_tasks(tmp_path, tmp_path / "out")


def test_ray_engine_gives_the_local_summary_and_isolates_faults(mixed, tmp_path, monkeypatch):
    pytest.importorskip("ray")
    src, local_out, _ = mixed
    ray_src = tmp_path / "in"
    shutil.copytree(src, ray_src)
    shutil.copy(SAMPLES / "walk_noisy_cam.npz", ray_src / "crash_me.npz")
    shutil.copy(SAMPLES / "walk_noisy_cam.npz", ray_src / "sleep_me.npz")
    monkeypatch.setenv("REFINE_BATCH_CRASH_ON", "crash_me.npz")
    monkeypatch.setenv("REFINE_BATCH_SLEEP_ON", "sleep_me.npz")
    out = tmp_path / "out"
    # the timeout counts from submission, so it includes a Ray worker's start (imports: seconds)
    code = main(["batch", str(ray_src), "-o", str(out), "--engine", "ray", "--jobs", "2", "--timeout", "15",
                 "--truth-dir", str(SAMPLES), *QUICK])
    assert code == 1
    ray_files = _by_file(_summary(out))
    assert ray_files.pop("crash_me.npz")["error"].startswith("worker crashed")
    assert ray_files.pop("sleep_me.npz")["error"] == "timed out after 15 s"

    def strip(files: dict[str, dict], root: Path) -> dict[str, dict]:  # all but timings and where the inputs are
        return {name: {**{k: v for k, v in f.items() if k != "seconds"}, "error": f["error"].replace(str(root), "IN")}
                for name, f in files.items()}

    assert strip(ray_files, ray_src) == strip(_by_file(_summary(local_out)), src)
    for name in GOOD:
        folder = Path(name).with_suffix("")
        ray_result, local_result = np.load(out / folder / "result.npz"), np.load(local_out / folder / "result.npz")
        np.testing.assert_array_equal(ray_result["joints"], local_result["joints"])
