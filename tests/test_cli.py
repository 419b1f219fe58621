"""The command line: end-to-end runs, and bad input that must fail cleanly (exit 2, one line, nothing written)."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO, SAMPLES

from refine.cli import main
from refine.io.writers import FORCE_POINTS_KEY, LEVEL_KEY, PHASE_KEYS, RESULT_KEYS, SEX_KEY
from refine.skeletons import CANONICAL_JOINTS


def _walk() -> dict:
    d = np.load(SAMPLES / "walk_noisy_world.npz")
    return {"joints": d["joints"], "joint_names": d["joint_names"], "fps": d["fps"]}


def _bad_files() -> dict[str, tuple[dict | bytes, str]]:
    w = _walk()
    nan = dict(w, joints=np.full_like(w["joints"], np.nan))
    short = dict(w, joints=w["joints"][:5])
    flat = dict(w, joints=w["joints"].reshape(len(w["joints"]), -1))
    two_people = dict(w, joints=np.stack([w["joints"], w["joints"]], axis=1))
    transposed = dict(w, joints=np.transpose(w["joints"], (1, 0, 2)))
    names = dict(w, joint_names=np.array([f"marker{i}" for i in range(19)]))
    nofps = {k: v for k, v in w.items() if k != "fps"}
    inf_fps = dict(w, fps=np.float64(np.inf))
    mm_as_m = dict(w, joints=w["joints"] * 1000, units=np.array("m"))
    pixels = np.full(w["joints"].shape[:2] + (2,), 300.0)
    bad_camera = dict(w, image_keypoints=pixels, intrinsics=np.array([1000.0, 640.0]))
    gap = dict(w, joints=w["joints"].copy())
    gap["joints"][20:120, CANONICAL_JOINTS.index("r_knee")] = np.nan
    return {
        "all_nan": (nan, "NaN"),
        "few_frames": (short, "at least 10"),
        "wrong_shape": (flat, "reshape it to (151, 19, 3)"),
        "two_people": (two_people, "looks like 2 people"),
        "transposed": (transposed, "transpose it to (151, 19, 3)"),
        "unknown_names": (names, "--skeleton"),
        "missing_fps": (nofps, "--fps"),
        "non_finite_fps": (inf_fps, "--fps"),
        "mm_as_m": (mm_as_m, "--units mm"),
        "long_gap": (gap, "r_knee"),
        "bad_intrinsics": (bad_camera, "intrinsics must be a 3x3 matrix"),
        "truncated": (b"PK\x03\x04 this is not the rest of a zip", "truncated"),
        "not_npz": (b"hello, world\n", "npz"),
    }


@pytest.mark.parametrize("case", sorted(_bad_files()))
def test_bad_input_fails_cleanly(case, tmp_path, capsys):
    content, needle = _bad_files()[case]
    src = tmp_path / f"{case}.npz"
    if isinstance(content, bytes):
        src.write_bytes(content)
    else:
        np.savez(src, **content)
    before = hashlib.sha256(src.read_bytes()).hexdigest()
    out = tmp_path / "out"
    code = main(["run", str(src), "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("refine: error:"), err
    assert needle in err[0]
    assert "Traceback" not in err[0]
    assert hashlib.sha256(src.read_bytes()).hexdigest() == before
    assert not out.exists()


@pytest.mark.parametrize("flags, needle", [
    (["-o", "{input}"], "a file of that name exists"),  # the input itself as the output directory
    (["-o", "{tmp}/afile"], "a file of that name exists"),
    (["-o", "{tmp}/out", "--stages", "contacts,dynamics"], "needs the kinematics stage"),
])
def test_bad_flags_fail_before_the_run_and_write_nothing(flags, needle, tmp_path, capsys):
    src = tmp_path / "walk.npz"
    src.write_bytes((SAMPLES / "walk_noisy_world.npz").read_bytes())
    (tmp_path / "afile").write_text("keep me")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    code = main(["run", str(src), *[f.format(input=src, tmp=tmp_path) for f in flags]])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("refine: error:") and needle in err[0], err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_run_writes_the_three_outputs_with_design_keys(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", str(SAMPLES / "walk_noisy_world.npz"), "--truth", str(SAMPLES / "walk_truth.npz"),
                 "-o", str(out)])
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "report.html", "result.npz"]
    with np.load(out / "result.npz") as z:
        assert sorted(z.files) == sorted((*RESULT_KEYS, *PHASE_KEYS, LEVEL_KEY, FORCE_POINTS_KEY, SEX_KEY))
        T = z["joints"].shape[0]
        assert z["contacts"].shape == (T, 4) and z["contacts"].dtype == bool
        assert z["forces"].shape == z[FORCE_POINTS_KEY].shape == (T, 4, 3) and z["com"].shape == (T, 3)
        stage = str(z["stage"])
        assert float(z["mass"]) == pytest.approx(72.6)  # from the truth file
        weight = float(z["mass"]) * 9.81
        assert abs(z["forces"][..., 2].sum(axis=1).mean() / weight - 1) < 0.1  # on average they carry the body
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["schema_version"] and doc["final_stage"] == stage == "dynamics"
    assert all(doc["stages"][s]["status"] == "ok" for s in ("input", "contacts", "kinematics", "dynamics"))
    assert doc["stages"]["contacts"]["contact_labels"].startswith("learned model")
    assert doc["stages"]["input"]["metrics"]["w_mpjpe_mm"] > 10  # noisy input vs its truth
    html = (out / "report.html").read_text()
    assert "W-MPJPE" in html and "http" not in html
    captured = capsys.readouterr()
    assert "W-MPJPE" in captured.out  # the table goes to stdout, progress to stderr
    assert "loaded walk_noisy_world.npz" in captured.err
    assert main(["run", str(SAMPLES / "walk_noisy_world.npz"), "-o", str(tmp_path / "q"), "--quiet",
                 "--stages", "contacts,kinematics"]) == 0
    assert capsys.readouterr() == ("", "")
    # the figures of the written result are the run's own: the implied forces of the joints' COM beside the written
    # one (they once came from the written COM, whose implied force is the written forces', and the COM gap was
    # missing). The file holds the final joints only, so their body model is rebuilt from them, with the feet the
    # recovery moved: within 0.05 % body weight and 0.01 mm of the run's (0.01 and 0.0014 here)
    assert main(["metrics", str(out / "result.npz"), "-o", str(tmp_path / "m.json")]) == 0
    again = json.loads((tmp_path / "m.json").read_text())["metrics"]
    ran = doc["stages"]["dynamics"]["metrics"]
    for key in ("implied_grf_max_pct_bw", "ballistic_pct_bw", "joints_residual_mean_pct_bw", "residual_max_pct_bw"):
        assert again[key] == pytest.approx(ran[key], abs=0.05), key
    assert again["com_gap_max_mm"] == pytest.approx(ran["com_gap_max_mm"], abs=0.01)
    assert again["skate_pct"] == ran["skate_pct"]


def test_metrics_command_prints_and_writes_json(tmp_path, capsys):
    out = tmp_path / "m.json"
    code = main(["metrics", str(SAMPLES / "walk_noisy_world.npz"), "--truth", str(SAMPLES / "walk_truth.npz"),
                 "-o", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "Penetration" in printed and "W-MPJPE" in printed
    assert "mm, one rigid alignment" in printed  # each figure with its unit
    doc = json.loads(out.read_text())
    assert doc["metrics"]["w_mpjpe_mm"] > 10 and doc["mass_kg"] == pytest.approx(72.6)


def test_metrics_of_a_result_file_uses_its_contacts(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(SAMPLES / "walk_noisy_world.npz"), "-o", str(out), "-q",
                 "--stages", "contacts,kinematics"]) == 0
    assert main(["metrics", str(out / "result.npz"), "-o", str(tmp_path / "m.json")]) == 0
    doc = json.loads((tmp_path / "m.json").read_text())
    assert doc["metrics"]["contact_labels"].startswith("result.npz")


def test_global_path_flag_reaches_the_loader_and_the_report(tmp_path):
    out = tmp_path / "rr"
    assert main(["run", str(SAMPLES / "walk_noisy_world.npz"), "-o", str(out), "-q", "--stages", "contacts,kinematics",
                 "--global-path", "drop"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    path = doc["input"]["global_path"]
    assert doc["input"]["root_relative"] and not path["kept"] and path["from"] == "flag"
    assert "global path was dropped, --global-path drop" in (out / "report.html").read_text()


def test_convert_and_inspect(tmp_path, capsys):
    dst = tmp_path / "walk.csv"
    assert main(["convert", str(SAMPLES / "walk_noisy_cam.npz"), "-o", str(dst)]) == 0
    assert dst.read_text().startswith("frame,time,pelvis_x")
    bvh = tmp_path / "walk.bvh"
    assert main(["convert", str(SAMPLES / "walk_truth.npz"), "-o", str(bvh)]) == 0
    assert bvh.read_text().startswith("HIERARCHY")
    assert main(["inspect", str(SAMPLES / "walk_noisy_cam.npz")]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["up"] == "-y" and info["frames"] == 151 and info["intrinsics_from"] == "none"
    assert main(["inspect", str(SAMPLES / "walk_noisy_cam.npz"), "--intrinsics", "1000,1000,640,360"]) == 0
    assert json.loads(capsys.readouterr().out)["intrinsics_from"] == "none (intrinsics without image keypoints)"
    with pytest.raises(SystemExit) as exit_:
        main(["inspect", str(SAMPLES / "walk_noisy_cam.npz"), "--intrinsics", "1000,1000"])
    assert exit_.value.code == 2 and "FX,FY,CX,CY" in capsys.readouterr().err


def test_stage_failure_exits_3_and_keeps_the_last_good_stage(tmp_path, monkeypatch):
    from refine import pipeline
    from refine.errors import StageError

    def broken(prev, config):
        raise StageError("solver did not converge (test)")

    monkeypatch.setitem(pipeline.STAGES, "contacts", broken)
    out = tmp_path / "out"
    assert main(["run", str(SAMPLES / "walk_noisy_world.npz"), "-o", str(out), "-q"]) == 3
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["failed_stage"] == "contacts" and doc["final_stage"] == "input"
    assert "did not converge" in doc["stages"]["contacts"]["message"]
    assert "failed" in (out / "report.html").read_text()


def test_console_entry_runs_as_a_subprocess():
    proc = subprocess.run([sys.executable, str(REPO / "cli.py"), "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "refine run" in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "refine", "run", "nope.npz", "-o", "x"], capture_output=True,
                          text=True, cwd=REPO)
    assert proc.returncode == 2 and "no such file" in proc.stderr and "Traceback" not in proc.stderr


def test_a_failed_dynamics_stage_exits_3_and_writes_the_kinematic_result_marked(tmp_path):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("[dynamics]\nmax_iterations = 1\n")  # IPOPT cannot finish in one iteration
    out = tmp_path / "out"
    assert main(["run", str(SAMPLES / "walk_noisy_world.npz"), "--config", str(cfg), "-o", str(out), "-q"]) == 3
    with np.load(out / "result.npz") as z:
        assert str(z["stage"]) == "kinematics"
        assert not np.any(z["forces"])
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["stages"]["dynamics"]["status"] == "failed"
    assert "IPOPT" in doc["stages"]["dynamics"]["message"] and "max_iterations" in doc["stages"]["dynamics"]["message"]


def test_metrics_command_writes_json_only_when_asked(tmp_path, monkeypatch, capsys):
    """Without -o it prints and writes nothing (it wrote FILE's stem + _metrics.json into the current directory,
    where every run's result.npz made the same result_metrics.json); -o onto the input is refused."""
    copy = tmp_path / "walk.npz"
    copy.write_bytes((SAMPLES / "walk_noisy_world.npz").read_bytes())
    monkeypatch.chdir(tmp_path)
    assert main(["metrics", str(copy)]) == 0
    assert "Penetration" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.npz"]
    before = copy.read_bytes()
    assert main(["metrics", str(copy), "-o", str(copy)]) == 2
    assert copy.read_bytes() == before


def test_stage_names_are_read_in_any_case(tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(SAMPLES / "walk_noisy_world.npz"), "-o", str(out), "-q", "--stages", " Contacts "]) == 0
    assert json.loads((out / "metrics.json").read_text())["final_stage"] == "contacts"
