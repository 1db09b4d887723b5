"""Files: results written atomically, corrupt or foreign files refused naming the file (no pickle),
output paths checked before work, and a reused output directory never mixing two runs."""

import json
import os
import time

import numpy as np
import pytest

import rac.experiments.paper as paper_mod
from rac.cli import main
from rac.errors import OutputPathError, RacError, ResultFileError, SimulationDivergedError
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.io import RunManifest, atomic_write_text, check_output_dir, check_output_file, read_json
from rac.sim import SimulationResult, simulate


@pytest.fixture(scope="module")
def result():
    ctrl, plant, q0 = build_adaptive(PaperConfig())
    return simulate(ctrl, plant, q0, duration=0.02)


@pytest.fixture
def saved(tmp_path, result):
    return result.save(tmp_path / "run.npz")


def _no_temp_files(d):
    return [p.name for p in d.iterdir() if p.name.endswith(".tmp")] == []


def test_round_trip(saved, result):
    back = SimulationResult.load(saved)
    np.testing.assert_array_equal(back.q, result.q)
    assert back.info["complete"] is True


@pytest.mark.parametrize("corrupt, why", [
    (lambda b: b[: len(b) // 2], "BadZipFile"),                       # truncated
    (lambda b: b"hello, not an archive", "not an .npz archive"),      # foreign bytes
    (lambda b: b"", "BadZipFile|not an .npz|EOF"),                    # empty
])
def test_corrupt_file_names_the_file(saved, corrupt, why):
    saved.write_bytes(corrupt(saved.read_bytes()))
    with pytest.raises(ResultFileError, match=why) as info:
        SimulationResult.load(saved)
    msg = str(info.value)
    assert str(saved) in msg and "allow_pickle" not in msg
    assert isinstance(info.value, ValueError)


def test_foreign_npz_files(tmp_path):
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ResultFileError, match="no metadata"):
        SimulationResult.load(tmp_path / "other.npz")
    np.savez(tmp_path / "obj.npz", meta=np.array([{"a": 1}], dtype=object))  # pickled: never loaded
    with pytest.raises(ResultFileError, match="obj.npz") as info:
        SimulationResult.load(tmp_path / "obj.npz")
    assert "allow_pickle" not in str(info.value)
    np.savez(tmp_path / "fmt.npz", meta=np.array(json.dumps({"format": "someone.else/7"})))
    with pytest.raises(ResultFileError, match="unknown result format 'someone.else/7'"):
        SimulationResult.load(tmp_path / "fmt.npz")
    np.savez(tmp_path / "bad.npz", meta=np.array("{not json"))
    with pytest.raises(ResultFileError, match="bad.npz"):
        SimulationResult.load(tmp_path / "bad.npz")
    np.save(tmp_path / "single.npy", np.zeros(3))
    with pytest.raises(ResultFileError, match="single.npy"):
        SimulationResult.load(tmp_path / "single.npy")


def test_missing_file(tmp_path):
    with pytest.raises(ResultFileError, match="path must be a file name"):
        SimulationResult.load(42)
    with pytest.raises(FileNotFoundError, match="no result file") as info:
        SimulationResult.load(tmp_path / "nope.npz")
    assert isinstance(info.value, RacError)


def test_save_is_atomic(tmp_path, saved, result, monkeypatch):
    """A save that fails half-way leaves the previous file intact and no temporary file."""
    before = saved.read_bytes()

    def half_written(f, **arrays):
        f.write(b"PK\x03\x04 half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez_compressed", half_written)
    with pytest.raises(OSError, match="No space left"):
        result.save(saved)
    assert saved.read_bytes() == before
    assert _no_temp_files(tmp_path)


def test_atomic_text_interrupted(tmp_path, monkeypatch):
    p = tmp_path / "metrics.json"
    atomic_write_text(p, "old\n")

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_text(p, "new\n")
    assert p.read_text() == "old\n" and _no_temp_files(tmp_path)


def test_atomic_files_get_open_permissions(tmp_path):
    """A result is as readable as a file open() would create (umask), not mkstemp's 0o600, and
    rewriting a file keeps its mode."""
    old = os.umask(0o022)
    try:
        p = atomic_write_text(tmp_path / "summary.md", "x\n")
        assert p.stat().st_mode & 0o777 == 0o644
        os.chmod(p, 0o640)
        atomic_write_text(p, "y\n")
        assert p.stat().st_mode & 0o777 == 0o640
    finally:
        os.umask(old)


def test_output_path_checks(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputPathError, match="must be a directory, got .*existing file"):
        check_output_dir(f, "--out")
    with pytest.raises(OutputPathError, match="is a file, not a directory"):
        check_output_dir(f / "sub", "--out")
    with pytest.raises(OutputPathError, match="must be a file name, got .*directory"):
        check_output_file(tmp_path, "--out")
    with pytest.raises(OutputPathError, match="cannot write in"):
        check_output_file("/proc/rac-test.npz", "--out")  # a directory no one can create files in
    assert check_output_dir(tmp_path / "new" / "dir") == tmp_path / "new" / "dir"
    assert not (tmp_path / "new").exists()  # checking creates nothing
    assert check_output_file(tmp_path / "a" / "run", suffix=".npz") == tmp_path / "a" / "run.npz"
    assert isinstance(OutputPathError("x"), OSError)


def test_read_json_names_the_file(tmp_path):
    p = tmp_path / "m.json"
    p.write_text('{"a": 1')
    with pytest.raises(ResultFileError, match="m.json"):
        read_json(p)


def test_manifest_clears_the_previous_run(tmp_path):
    d = tmp_path / "out"
    d.mkdir()
    (d / "metrics.json").write_text('{"format": "rac.metrics/1"}')
    (d / "adaptive.npz").write_text("someone else's file of the same name: kept")
    (d / "extra.npz").write_text("old, listed by the old manifest")
    (d / "mine.txt").write_text("the user's own file")
    (d / "run.json").write_text(json.dumps({"files": ["extra.npz", "../outside"]}))
    (tmp_path / "outside").write_text("never touched")
    time.sleep(0.05)  # older than the run by more than the file system's clock tick
    m = RunManifest(d, "test", ["metrics.json", "adaptive.npz"])
    assert m.start() == ["extra.npz", "metrics.json"]
    assert sorted(p.name for p in d.iterdir()) == ["adaptive.npz", "mine.txt", "run.json"]
    assert (tmp_path / "outside").exists()
    data = json.loads((d / "run.json").read_text())
    assert data["complete"] is False and data["files"] == []
    (d / "metrics.json").write_text("new")
    (d / "figs").mkdir()
    (d / "figs" / "a.png").write_text("new figure")
    m.finish(True)
    data = json.loads((d / "run.json").read_text())
    assert data["complete"] is True and data["files"] == ["figs/a.png", "metrics.json"] and "reason" not in data
    m2 = RunManifest(d, "test again", [])
    assert m2.start() == ["figs/a.png", "metrics.json"]  # what the manifest listed, in subfolders too
    assert not (d / "figs" / "a.png").exists() and (d / "mine.txt").exists()


def test_reproduce_reusing_a_directory_never_mixes_runs(tmp_path, monkeypatch, capsys):
    """A run that fails after an earlier complete one leaves no file of the old run behind."""
    out = tmp_path / "out"
    assert main(["reproduce", "--out", str(out), "--only", "adaptive", "--duration", "0.05", "--quiet"]) == 0
    assert json.loads((out / "run.json").read_text())["complete"] is True
    assert (out / "adaptive.npz").is_file()

    def fails(cfg, on_sample=None):
        raise SimulationDivergedError(0.0, "a failure before any sample", partial=None)

    monkeypatch.setattr(paper_mod, "run_adaptive", fails)
    assert main(["reproduce", "--out", str(out), "--only", "adaptive", "--duration", "0.05", "--quiet"]) == 3
    assert not (out / "adaptive.npz").exists()  # the old run's result is gone, not passed off as this one's
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["complete"] is False and "a failure before any sample" in manifest["reason"]
    assert manifest["files"] == ["metrics.json", "report.md"]  # the report says the run failed
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is False and "a failure before any sample" in metrics["reason"]
    assert _no_temp_files(out)


def test_simulate_out_checked_before_the_run(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["simulate", "rpr", "--frame", "ee", "--task", "planar", "--out", str(f / "run.npz")]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # no summary line: the run never started
    assert captured.err.startswith("rac: error: --out")
