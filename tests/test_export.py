"""Exports (refine.export, refine.io.opensim) of a real result: the Gait2354 walk with monocular-like noise
refined by the full pipeline. OpenSim files are read back by readers written against OpenSim's formats."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from conftest import SAMPLES, shared_path

from refine.cli import main
from refine.config import RunConfig
from refine.dynamics import DynamicsConfig
from refine.export import FORMATS, export, table_columns
from refine.floor import Floor
from refine.io import load
from refine.io.opensim import OSIM_FROM_REFINE, UNLOADED_N, foot_loads, read_external_loads, read_mot
from refine.io.result import read_result
from refine.io.trc import read_trc_markers
from refine.io.writers import FORCE_POINTS_KEY, LEVEL_KEY, PHASE_KEYS, RESULT_KEYS, SEX_KEY, write_result_npz
from refine.pipeline import run
from refine.skeletons import CONTACT_POINTS

FEET = {"r": ("", (2, 3)), "l": ("1_", (0, 1))}  # .mot prefix, (heel, toe) indices in CONTACT_POINTS


@pytest.fixture(scope="module")
def result():
    result = run(load(SAMPLES / "walk_noisy_world.npz"), RunConfig())
    assert result.final.name == "dynamics"
    return result


@pytest.fixture(scope="module")
def result_path(result, tmp_path_factory):
    path = tmp_path_factory.mktemp("run") / "result.npz"
    write_result_npz(result, path)
    return path


@pytest.fixture(scope="module")
def saved(result_path):
    return read_result(result_path)


@pytest.fixture(scope="module")
def exported(result_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    files = export(result_path, ",".join(FORMATS), out)
    return out, files


def _points(saved) -> np.ndarray:
    return np.stack([saved.motion[p] for p in CONTACT_POINTS], axis=1)


def test_forces_act_on_the_soles_at_their_points_or_ahead_of_the_toes(result, saved):
    """A point's force acts at it or beside it across its foot's sole (up to sole_half_width heel-toe lengths
    either side), a toe's also up to toe_pad heel-toe lengths ahead of it along the floor; the refined walk uses
    both, the pad at push-off. The written points are off the optimized ones by the recovery's foot gap."""
    points, at, n = _points(saved), saved.force_points, saved.floor.normal
    stance, config, gap = saved.contacts.labels, DynamicsConfig(), result.final.solver["foot_gap_max_m"] + 1e-9
    sides = []
    for heel, toe in ((0, 1), (2, 3)):
        foot = points[:, toe] - points[:, heel]
        length = np.linalg.norm(foot, axis=1)[stance[:, toe] | stance[:, heel]].max()  # it varies: on the ankle
        along = foot / np.linalg.norm(foot, axis=1, keepdims=True)
        across = np.cross(n, along)
        for point in (heel, toe):
            on = stance[:, point]
            off = (at[:, point] - points[:, point])[on]
            ahead, side = np.einsum("ij,ij->i", off, along[on]), np.einsum("ij,ij->i", off, across[on])
            assert np.abs(side).max() <= config.sole_half_width * length + gap
            assert np.abs(off @ n).max() < 2e-3 + gap  # along the floor
            # along the foot by no more than the sole's offset turned a few degrees: the sole lies across the
            # kinematic foot, off the written one by a few degrees
            slack = gap + np.sin(np.radians(3)) * config.sole_half_width * length
            if point == heel:
                assert np.abs(ahead).max() <= slack
            else:
                assert ahead.min() > -slack and ahead.max() < config.toe_pad * length + slack
                loaded = saved.forces[on, point] @ n > 0.2 * saved.mass * 9.81
                assert ahead[loaded].max() > 0.1 * length  # used at push-off
            sides.append(np.abs(side).max())
    assert max(sides) > 0.05 * length  # and the sole's width


def _mot_vectors(labels: list[str], data: np.ndarray, prefix: str) -> np.ndarray:
    """Columns prefix + x, y, z of a .mot table, rotated back to refine's frame."""
    return data[:, [labels.index(prefix + a) for a in "xyz"]] @ OSIM_FROM_REFINE


def test_result_npz_holds_phases(result_path, saved):
    with np.load(result_path) as z:
        assert set(RESULT_KEYS) | set(PHASE_KEYS) | {LEVEL_KEY, FORCE_POINTS_KEY, SEX_KEY} == set(z.files)
        T = z["joints"].shape[0]
        assert z["phases"].shape == z["phase_amplitudes"].shape == (T, 4)
        assert np.all((z["phases"] >= 0) & (z["phases"] < 1))
        np.testing.assert_array_equal(saved.phases, z["phases"])
    assert np.median(saved.phase_amplitudes) > 0.8  # a walk: every point cycles


def test_a_result_without_phases_is_read_and_exported(result_path, saved, tmp_path):
    with np.load(result_path) as z:
        old = {k: z[k] for k in RESULT_KEYS}
    np.savez(tmp_path / "old.npz", **old)
    back = read_result(tmp_path / "old.npz")
    np.testing.assert_allclose(back.phases, saved.phases, atol=1e-12)
    np.testing.assert_array_equal(back.force_points, _points(saved))  # at the contact points, as then
    assert [p.name for p in export(tmp_path / "old.npz", "csv", tmp_path)] == ["old.csv"]
    assert back.floor.levels == () and back.sex == "male"  # written before the table was recorded: the default


def test_the_floor_levels_of_a_result_are_read_back(result_path, tmp_path):
    with np.load(result_path) as z:
        arrays = {k: z[k] for k in z.files} | {LEVEL_KEY: np.array([0.31])}
    np.savez(tmp_path / "box.npz", **arrays)
    assert read_result(tmp_path / "box.npz").floor.levels == (0.31,)


def test_mot_round_trip_recovers_the_forces_exactly(saved, exported):
    header, labels, data = read_mot(exported[0] / "result_grf.mot")
    T = saved.motion.n_frames
    assert header["nRows"] == str(T) and header["nColumns"] == str(len(labels)) == "19"
    np.testing.assert_allclose(data[:, 0], np.arange(T) / saved.motion.fps, rtol=0, atol=1e-15)
    for prefix, (heel, toe) in FEET.values():
        force = _mot_vectors(labels, data, prefix + "ground_force_v")
        np.testing.assert_array_equal(force, saved.forces[:, heel] + saved.forces[:, toe])
        assert np.abs(force[:, 2]).max() > 500  # a real stance, not zeros


def test_mot_wrench_equals_the_point_forces(saved, exported):
    """Force F at the CoP c plus the free moment equals the heel and toe forces' moment about the origin;
    c lies on the floor and the moment at c is along the floor normal (its horizontal part vanishes)."""
    _, labels, data = read_mot(exported[0] / "result_grf.mot")
    n, q = saved.floor.normal, saved.floor.point
    points = saved.force_points
    for prefix, (heel, toe) in FEET.values():
        F = _mot_vectors(labels, data, prefix + "ground_force_v")
        c = _mot_vectors(labels, data, prefix + "ground_force_p")
        torque = _mot_vectors(labels, data, prefix + "ground_torque_")
        moment = np.cross(points[:, heel], saved.forces[:, heel]) + np.cross(points[:, toe], saved.forces[:, toe])
        loaded = F @ n > UNLOADED_N
        assert 40 < loaded.sum() < len(F) - 40  # stance and swing
        np.testing.assert_allclose(np.cross(c, F)[loaded] + torque[loaded], moment[loaded], rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.cross(torque, n), 0.0, atol=1e-12)
        np.testing.assert_allclose((c - q) @ n, 0.0, atol=1e-12)
        assert np.all(np.isfinite(data))
        assert np.abs(torque @ n).max() > 0.1  # a free moment is there


def test_cop_lies_between_heel_and_toe_when_both_are_loaded(saved, exported):
    """Between the heel and where the toe's force acts (on its pad)."""
    _, labels, data = read_mot(exported[0] / "result_grf.mot")
    n = saved.floor.normal
    points = saved.force_points
    for prefix, (heel, toe) in FEET.values():
        c = _mot_vectors(labels, data, prefix + "ground_force_p")
        both = (saved.forces[:, heel] @ n > UNLOADED_N) & (saved.forces[:, toe] @ n > UNLOADED_N)
        assert both.sum() > 20
        axis = points[both, toe] - points[both, heel]
        length = np.linalg.norm(axis, axis=1)
        rel = c[both] - points[both, heel]
        along = np.einsum("ij,ij->i", rel, axis) / length
        side = np.cross(n, axis)  # in the floor, across the foot
        across = np.einsum("ij,ij->i", rel, side / np.linalg.norm(side, axis=1)[:, None])
        assert np.all(along > -0.01) and np.all(along < length + 0.01)  # within 1 cm of the segment
        assert np.abs(across).max() < 0.01


def test_a_foot_on_a_raised_level_has_its_centre_of_pressure_on_that_level():
    """The left foot stands on a 30 cm box top (a level of the floor), the right one on the floor: each CoP is
    the normal-force-weighted point of its foot's points, on its own support, with no free moment."""
    floor = Floor(np.array([0.0, 0.0, 1.0]), np.zeros(3), levels=(0.3,))
    points = np.array([[[0.0, 0.1, 0.3], [0.2, 0.1, 0.3], [0.5, -0.1, 0.0], [0.7, -0.1, 0.0]]])
    forces = np.array([[[0.0, 0.0, 300.0], [0.0, 0.0, 100.0], [0.0, 0.0, 200.0], [0.0, 0.0, 200.0]]])
    loads = foot_loads(forces, points, floor)
    np.testing.assert_allclose(loads["l"][1][0], [0.05, 0.1, 0.3], atol=1e-12)
    np.testing.assert_allclose(loads["r"][1][0], [0.6, -0.1, 0.0], atol=1e-12)
    assert abs(loads["l"][2][0]) < 1e-9 and abs(loads["r"][2][0]) < 1e-9


def test_trc_round_trip(saved, exported):
    markers, fps, units, start = read_trc_markers(exported[0] / "result.trc")
    assert (fps, units, start) == (saved.motion.fps, "mm", 0.0)
    assert list(markers) == list(saved.motion.joint_names)
    back = np.stack([markers[n] for n in saved.motion.joint_names], axis=1) / 1000.0 @ OSIM_FROM_REFINE
    np.testing.assert_allclose(back, saved.motion.joints, rtol=0, atol=1e-12)


def test_external_loads_point_at_the_mot_columns(exported):
    datafile, forces = read_external_loads(exported[0] / "result_grf.xml")
    assert datafile == "result_grf.mot"
    _, labels, _ = read_mot(exported[0] / datafile)
    assert {f["applied_to_body"] for f in forces.values()} == {"calcn_r", "calcn_l"}
    for f in forces.values():
        assert f["force_expressed_in_body"] == f["point_expressed_in_body"] == "ground"
        for key in ("force_identifier", "point_identifier", "torque_identifier"):
            assert all(f[key] + a in labels for a in "xyz")
    assert forces["right"]["force_identifier"] == "ground_force_v"
    assert forces["left"]["force_identifier"] == "1_ground_force_v"


def _header_lines(path, stop) -> list[str]:
    lines = path.read_text().splitlines()
    return [line.rstrip("\t") for line in lines[:stop]]


def test_headers_follow_the_opensim_example_files(exported):
    ref_mot = shared_path("raw", "opensim", "subject01_walk1_grf.mot")
    ref_trc = shared_path("raw", "opensim", "subject01_walk1.trc")
    mine, ref = _header_lines(exported[0] / "result_grf.mot", 20), _header_lines(ref_mot, 20)
    end_mine, end_ref = mine.index("endheader"), ref.index("endheader")
    assert mine[0] == "result_grf.mot" and ref[0] == ref_mot.name  # line 1: the file name
    keys = [[line.split("=")[0] for line in lines[:end] if "=" in line] for lines, end in
            ((mine, end_mine), (ref, end_ref))]
    assert keys[0] == keys[1] == ["version", "nRows", "nColumns", "inDegrees"]
    assert mine[end_mine + 1].split("\t") == ref[end_ref + 1].split("\t")  # the same columns, tab-separated
    trc, ref_t = _header_lines(exported[0] / "result.trc", 6), _header_lines(ref_trc, 6)
    assert trc[0].split("\t")[:3] == ref_t[0].split("\t")[:3] == ["PathFileType", "4", "(X/Y/Z)"]
    assert trc[1] == ref_t[1]  # the eight header keys
    assert trc[2].split("\t")[4] == ref_t[2].split("\t")[4] == "mm"
    assert trc[3].split("\t")[:2] == ref_t[3].split("\t")[:2] == ["Frame#", "Time"]
    assert trc[4].split("\t")[2:5] == ref_t[4].split("\t")[2:5] == ["X1", "Y1", "Z1"]
    assert trc[5] == ref_t[5] == ""
    assert read_trc_markers(ref_trc)[1] == 60.0  # the same reader parses OpenSim's own file
    header, _, data = read_mot(ref_mot)
    assert data.shape == (int(header["nRows"]), int(header["nColumns"])) == (1501, 19)


def test_bvh_round_trip_within_1mm(saved, exported):
    back = load(exported[0] / "result.bvh")
    assert back.joint_names == saved.motion.joint_names
    assert np.linalg.norm(back.joints - saved.motion.joints, axis=-1).max() < 1e-3


def _expected_rows(saved) -> np.ndarray:
    T = saved.motion.n_frames
    return np.column_stack([np.arange(T) / saved.motion.fps, saved.motion.joints.reshape(T, -1),
                            saved.contacts.labels, saved.forces.reshape(T, -1), saved.force_points.reshape(T, -1),
                            saved.com, saved.phases, saved.phase_amplitudes])


def test_csv_has_the_stated_columns_units_and_frame(saved, exported):
    text = (exported[0] / "result.csv").read_text().splitlines()
    comments = [line for line in text if line.startswith("#")]
    assert "s," in comments[1] and " m," in comments[1] and " N," in comments[1]
    assert "+Z up" in comments[2] and "floor normal" in comments[2]
    rows = list(csv.reader(line for line in text if not line.startswith("#")))
    cols = table_columns(saved.motion.joint_names)
    assert rows[0] == cols and len(cols) == 1 + 57 + 4 + 12 + 12 + 3 + 4 + 4
    values = np.array(rows[1:], dtype=float)
    np.testing.assert_allclose(values, _expected_rows(saved), rtol=0, atol=5e-7)


def test_json_has_the_stated_columns_units_and_frame(saved, exported):
    doc = json.loads((exported[0] / "result.json").read_text())
    assert doc["units"]["position"] == "m" and doc["units"]["force"] == "N" and doc["units"]["time"] == "s"
    assert "+Z up" in doc["frame"] and doc["floor"]["normal"] == saved.floor.normal.tolist()
    assert doc["columns"] == table_columns(saved.motion.joint_names)
    np.testing.assert_allclose(np.array(doc["rows"]), _expected_rows(saved), rtol=0, atol=5e-7)


def test_cli_export_writes_every_format(result_path, tmp_path):
    out = tmp_path / "out"
    assert main(["export", str(result_path), "--format", "opensim,bvh,csv,json", "-o", str(out), "-q"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["result.trc", "result_grf.mot", "result_grf.xml", "result.bvh", "result.csv", "result.json"])


@pytest.mark.parametrize("args, needle", [(["missing.npz", "--format", "csv"], "not a readable result.npz"),
                                          (["RESULT", "--format", "fbx"], "unknown export format fbx")])
def test_cli_export_bad_input_is_one_line_exit_2(result_path, tmp_path, capsys, args, needle):
    args = [str(result_path) if a == "RESULT" else str(tmp_path / a) if a.endswith(".npz") else a for a in args]
    assert main(["export", *args, "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("refine: error:") and needle in err[0]
    assert not (tmp_path / "out").exists()


def test_run_export_option_exports_into_the_output(tmp_path):
    out = tmp_path / "run"
    code = main(["run", str(SAMPLES / "walk_noisy_world.npz"), "--truth", str(SAMPLES / "walk_truth.npz"),
                 "--stages", "contacts", "-o", str(out), "--export", "csv,opensim", "-q"])
    assert code == 0
    assert {"result.npz", "result.csv", "result.trc", "result_grf.mot", "result_grf.xml"} <= {
        p.name for p in out.iterdir()}


def test_opensim_reads_the_files(exported):
    osim = pytest.importorskip("opensim")
    out = exported[0]
    assert osim.TimeSeriesTableVec3(str(out / "result.trc")).getNumRows() == 151
    assert osim.Storage(str(out / "result_grf.mot")).getSize() == 151
    assert osim.ExternalLoads(str(out / "result_grf.xml"), True).getSize() == 2
