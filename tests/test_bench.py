"""refine bench: discovery and pairing in a data tree, tiling, the tables, failure exit codes, the header."""

from __future__ import annotations

import json
import math
import shutil
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import SAMPLES

from refine.bench import discover, run_scaling, runner, select, there_and_back
from refine.bench.aggregate import summarize
from refine.bench.environment import machine
from refine.bench.suite import FEET, Case
from refine.cli import main
from refine.config import RunConfig
from refine.errors import InputError
from refine.io import load
from refine.report import METRICS

WALK, DROP = "gait2354_subject01_walk1", "opencap_s4_DJ1"


def make_tree(root, noisy: dict[str, str], truths: dict[str, str]):
    """A data tree in the ../shared/data layout from the bundled samples: forceplate_noisy/<name>.npz and
    forceplate/<trial>.npz copied from data_samples/<sample>.npz."""
    for folder, files in (("forceplate_noisy", noisy), ("forceplate", truths)):
        (root / folder).mkdir(parents=True, exist_ok=True)
        for name, sample in files.items():
            shutil.copy(SAMPLES / f"{sample}.npz", root / folder / f"{name}.npz")
    return root


@pytest.fixture(scope="module")
def walk_tree(tmp_path_factory):
    return make_tree(tmp_path_factory.mktemp("data"), {f"{WALK}__world": "walk_noisy_world",
                                                        f"{WALK}__cam": "walk_noisy_cam"},
                     {WALK: "walk_truth"})


def test_the_suite_pairs_noisy_inputs_with_their_truth_and_skips_orphans(tmp_path):
    tree = make_tree(tmp_path, {f"{WALK}__world": "walk_noisy_world", f"{WALK}__cam": "walk_noisy_cam",
                                f"{DROP}__rootrel": "dropjump_noisy_rootrel", "no_truth__world": "walk_noisy_world"},
                     {WALK: "walk_truth", DROP: "dropjump_truth"})
    groups = discover(tree)
    assert list(groups) == ["forceplate", "forceplate_noisy", "footless"]
    pairs = {c.name: c.truth.name for c in groups["forceplate_noisy"]}
    assert pairs == {f"{WALK}__world": f"{WALK}.npz", f"{WALK}__cam": f"{WALK}.npz",
                     f"{DROP}__rootrel": f"{DROP}.npz"}
    assert [(c.input, c.truth) for c in groups["footless"]] == [(c.input, c.truth) for c in groups["forceplate_noisy"]]
    assert all(c.without == FEET and not n.without for c, n in zip(groups["footless"], groups["forceplate_noisy"],
                                                                   strict=True))
    assert all(c.truth == c.input for c in groups["forceplate"])  # clean mocap is its own truth
    quick = select(groups, quick=True)  # the first two noisy files by name, no clean group
    assert {g: [c.name for c in cs] for g, cs in quick.items()} == {"forceplate_noisy": [f"{WALK}__cam",
                                                                                        f"{WALK}__world"]}
    assert list(select(groups, only=["forceplate"])) == ["forceplate"]
    with pytest.raises(InputError, match="unknown group"):
        select(groups, only=["forceplates"])
    with pytest.raises(InputError, match="nothing to run"):
        select(groups, only=["mediapipe33"])


def test_tiling_forwards_and_backwards_is_continuous_at_the_seams():
    motion = load(SAMPLES / "walk_noisy_world.npz")
    n, tiled = motion.n_frames, there_and_back(motion, 7.0)
    assert tiled.n_frames == round(7.0 * motion.fps) > 2 * n
    step = lambda j: np.linalg.norm(np.diff(j, axis=0), axis=-1).max()  # noqa: E731
    assert step(tiled.joints) <= step(motion.joints) + 1e-12
    np.testing.assert_array_equal(tiled.joints[n - 1 + np.arange(1, n)], motion.joints[n - 1 - np.arange(1, n)])
    np.testing.assert_array_equal(tiled.joints[2 * n - 2], motion.joints[0])  # back at the start, then forwards
    np.testing.assert_array_equal(tiled.joints[2 * n - 1], motion.joints[1])


def test_worst_follows_the_direction_of_each_figure():
    assert summarize([1.0, 3.0, float("nan"), None], "low") == {"mean": 2.0, "worst": 3.0, "n": 2}
    assert summarize([0.9, 0.5], "high")["worst"] == 0.5
    assert summarize([4.0, 5.0], None)["worst"] is None
    assert summarize([None], "low") == {"mean": None, "worst": None, "n": 0}


def test_bench_writes_every_figure_per_stage_with_the_command_and_machine_on_top(walk_tree, tmp_path):
    out = tmp_path / "bench"
    assert main(["bench", "--data", str(walk_tree), "--only", "forceplate_noisy", "--no-scaling", "-o", str(out),
                 "-q"]) == 0
    md = (out / "BENCHMARKS.md").read_text()
    head = md.split("## Per group")[0]
    assert f"`refine bench --data {walk_tree} --only forceplate_noisy --no-scaling -o {out}`" in head
    m = machine()
    assert f"{m['cores']} cores" in head and m["cpu"] in head and "casadi" in head and "git commit" in head
    for label, unit, _ in METRICS.values():
        assert f"| {label} ({unit}) |" in md
    doc = json.loads((out / "bench.json").read_text())
    assert {r["file"] for r in doc["files"]} == {f"{WALK}__world", f"{WALK}__cam"}
    group = doc["groups"]["forceplate_noisy"]
    assert group["status"]["dynamics"] == {"ok": 2}
    dyn = group["figures"]["dynamics"]
    for key in ("vgrf_left_rmse_pct_bw", "w_mpjpe_mm", "contact_f1_left", "residual_mean_pct_bw", "skate_pct"):
        assert dyn[key]["n"] == 2 and math.isfinite(dyn[key]["mean"]), key
    assert dyn["w_mpjpe_mm"]["worst"] >= dyn["w_mpjpe_mm"]["mean"]
    # the heuristic baseline's F1 is its own run, reported beside the model's
    assert group["baseline"]["contact_f1_left"]["n"] == 2
    assert all(r["baseline"]["contact_labels"].startswith("rule") for r in doc["files"])
    timing = group["seconds_per_second"]
    assert all(timing[s]["pooled"] > 0 for s in ("contacts", "kinematics", "dynamics", "total"))
    assert "## Contact baseline" in md and "| forceplate_noisy |" in md and "Rempe" in md and "## Appendix" in md


def test_each_stage_is_timed_by_its_fastest_run(monkeypatch):
    times = iter([(0.5, 2.0), (0.25, 3.0), (0.1, 0.1)])  # two pipeline runs, then the baseline

    def fake_run(motion, config, truth):
        a, b = next(times)
        reports = [SimpleNamespace(name=n, status="ok", seconds=t, message="") for n, t in (("input", a),
                                                                                           ("kinematics", b))]
        return SimpleNamespace(reports=reports, metrics={"kinematics": {"w_mpjpe_mm": 1.0}}, mass=70.0,
                               mass_source="given", failed=None)

    monkeypatch.setattr(runner, "run", fake_run)
    record = runner.run_case(Case("forceplate_noisy", SAMPLES / "walk_noisy_world.npz", None), RunConfig(), runs=2)
    assert [record["stages"][n]["seconds"] for n in ("input", "kinematics")] == [0.25, 2.0]
    assert record["stages"]["kinematics"]["s_per_s"] == pytest.approx(2.0 / record["duration_s"])


def test_a_crashing_stage_makes_the_bench_exit_nonzero(tmp_path):
    tree = make_tree(tmp_path / "data", {f"{WALK}__world": "walk_noisy_world"}, {WALK: "walk_truth"})
    cfg = tmp_path / "cfg.toml"
    cfg.write_text("[dynamics]\nmax_iterations = 1\n")  # IPOPT cannot finish in one iteration
    out = tmp_path / "bench"
    assert main(["bench", "--data", str(tree), "--quick", "--no-scaling", "--config", str(cfg), "-o", str(out),
                 "-q"]) == 3
    doc = json.loads((out / "bench.json").read_text())
    assert doc["files"][0]["stages"]["dynamics"]["status"] == "failed"
    assert doc["failures"] and "dynamics" in doc["failures"][0]
    assert "dynamics: 1 failed" in (out / "BENCHMARKS.md").read_text()


def test_scaling_runs_each_length_in_a_fresh_process_and_measures_its_memory():
    rows = run_scaling(SAMPLES / "walk_noisy_world.npz", (3.0,))
    (row,) = rows
    assert row["status"] == "ok" and row["frames"] == 180
    assert {s for s, st in row["stages"].items() if st["status"] == "ok"} == {"input", "contacts", "kinematics",
                                                                             "dynamics"}
    assert 50 < row["peak_rss_mb"] < 4096 and row["total_s_per_s"] > 0


def test_a_footless_case_is_read_as_a_skeleton_without_feet_would_be():
    """The footless group's input: its heels and toes left out of the file, so the loader synthesizes them (and
    the figures leave them out) as for H3.6M-17 input; every other joint as the file has it."""
    full = runner.load_case(Case("forceplate_noisy", SAMPLES / "walk_noisy_world.npz", None), RunConfig())
    footless = runner.load_case(Case("footless", SAMPLES / "walk_noisy_world.npz", None, without=FEET), RunConfig())
    feet = [footless.joint_names.index(n) for n in FEET]
    assert footless.synthesized[feet].all() and not full.synthesized[feet].any()
    rest = [i for i in range(len(full.joint_names)) if i not in feet and not full.synthesized[i]]
    np.testing.assert_array_equal(footless.joints[:, rest], full.joints[:, rest])
    assert np.abs(footless.joints[:, feet] - full.joints[:, feet]).max() > 0.01
