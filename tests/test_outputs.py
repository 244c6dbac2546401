"""Outputs are written whole or not at all (gaitsim/core/outputs.py), and the command line refuses
bad numbers and bad output paths before any work: the findings of the issue "Nothing lost, nothing
silent" about writing, each with the probe that found it."""
import errno
import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from gaitsim.cli import main
from gaitsim.core.outputs import MANIFEST, OutputError, output_folder, write_file_atomically


def _run(target, files: dict, **kw):
    with output_folder(target, **kw) as out:
        for name, text in files.items():
            (out / name).write_text(text)
    return target


def _consistent(folder) -> dict:
    """The folder's run.json, after checking that it lists exactly the files beside it, unchanged."""
    manifest = json.loads((folder / MANIFEST).read_text())
    assert manifest["complete"] is True
    present = {p.name for p in folder.iterdir()} - {MANIFEST}
    assert present == set(manifest["files"])
    for name, entry in manifest["files"].items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == entry["sha256"], name
    return manifest


def test_a_run_replaces_the_previous_one_whole(tmp_path):
    target = tmp_path / "run"
    _run(target, {"a.csv": "1", "walk.gif": "old animation"})
    _run(target, {"a.csv": "2"})
    assert (target / "a.csv").read_text() == "2"
    assert not (target / "walk.gif").exists()  # --no-animation used to leave the last run's GIF
    assert _consistent(target)["files"].keys() == {"a.csv"}
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no staging folder left behind


def test_a_failing_run_leaves_the_previous_one_intact(tmp_path):
    target = _run(tmp_path / "run", {"a.csv": "old"})
    with pytest.raises(RuntimeError):
        with output_folder(target) as out:
            (out / "a.csv").write_text("half")
            raise RuntimeError("the walk fell over in the figures")
    assert (target / "a.csv").read_text() == "old"
    _consistent(target)
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_a_full_disk_gives_one_clear_error_and_keeps_the_previous_run(tmp_path):
    target = _run(tmp_path / "run", {"a.csv": "old"})
    with pytest.raises(OutputError, match=r"run: cannot write the output \(No space left on device\); the previous"):
        with output_folder(target) as out:
            (out / "a.csv").write_text("new")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # what write() raises on a full disk
    assert (target / "a.csv").read_text() == "old"


def test_an_error_reading_an_input_is_not_reported_as_a_write_failure(tmp_path):
    with pytest.raises(FileNotFoundError):
        with output_folder(tmp_path / "run"):
            open(tmp_path / "missing_settings.toml").close()


def test_a_folder_that_no_run_wrote_is_never_replaced(tmp_path):
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "chapter1.tex").write_text("years of work")
    with pytest.raises(OutputError, match="thesis: holds files that no gaitsim run wrote"):
        _run(mine, {"a.csv": "1"})
    assert [p.name for p in mine.iterdir()] == ["chapter1.tex"]
    (tmp_path / "empty").mkdir()
    _consistent(_run(tmp_path / "empty", {"a.csv": "1"}))  # an empty folder is fine


def test_an_output_folder_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(OutputError, match="notes.txt: is a file, not a folder"):
        _run(tmp_path / "notes.txt", {})
    with pytest.raises(OutputError, match="notes.txt is a file, not a folder"):
        _run(tmp_path / "notes.txt" / "run", {})


def test_an_uncreatable_folder_is_one_error(tmp_path, monkeypatch):
    from pathlib import Path

    def denied(self, *a, **k):
        raise PermissionError(errno.EACCES, "Permission denied", str(self))

    monkeypatch.setattr(Path, "mkdir", denied)
    with pytest.raises(OutputError, match="cannot create the output folder: Permission denied"):
        _run(tmp_path / "run", {})


def test_the_manifest_records_the_inputs_and_the_api_job(tmp_path):
    settings = tmp_path / "walk.toml"
    settings.write_text("[initial]\nspeed = 1.2\n")
    manifest = _consistent(_run(tmp_path / "run", {"a.csv": "1"}, inputs=[settings], job="test job"))
    assert manifest["inputs"][str(settings)]["sha256"] == hashlib.sha256(settings.read_bytes()).hexdigest()
    assert manifest["command"] == "python API: test job"


WRITER = textwrap.dedent("""
    import sys, time
    from gaitsim.core.outputs import output_folder
    target, tag, pause = sys.argv[1], sys.argv[2], float(sys.argv[3])
    with output_folder(target) as out:
        for k in range(20):
            (out / f"part{k}.csv").write_text(tag * 1000)
            time.sleep(pause)
""")


def test_kill_9_mid_run_leaves_the_previous_run_and_the_next_run_clears_the_debris(tmp_path):
    target = _run(tmp_path / "run", {"a.csv": "old"})
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(target), "n", "0.5"])
    deadline = time.time() + 30
    while not list(tmp_path.glob(".run.partial-*/part1.csv")) and time.time() < deadline:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert (target / "a.csv").read_text() == "old"
    _consistent(target)
    assert list(tmp_path.glob(".run.partial-*"))  # the killed run's staging folder, outside the target
    _run(target, {"b.csv": "new"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_run_that_finds_the_folder_taken_after_its_check_swaps_with_it(tmp_path, monkeypatch):
    """The race behind a rare failure of the test below (CI, 2 cores loaded): both runs saw no
    folder, the first renamed its staging into place, the second's rename met a folder not empty."""
    from gaitsim.core import outputs

    staging, target = tmp_path / ".run.partial-1", tmp_path / "run"
    staging.mkdir()
    (staging / "mine.csv").write_text("mine")
    target.mkdir()
    (target / "theirs.csv").write_text("theirs")
    real_exists = Path.exists
    monkeypatch.setattr(Path, "exists", lambda p: False if p == target else real_exists(p))
    outputs._swap_into_place(staging, target)
    assert sorted(p.name for p in target.iterdir()) == ["mine.csv"]


def test_two_runs_into_one_folder_leave_one_whole_run(tmp_path):
    """Two `gaitsim walk` runs into one folder used to leave a CSV of one beside a JSON of the other."""
    target = tmp_path / "run"
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(target), tag, "0.01"]) for tag in "xy"]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    manifest = _consistent(target)
    assert len({(target / name).read_text()[0] for name in manifest["files"]}) == 1


def test_single_files_are_replaced_atomically(tmp_path):
    path = write_file_atomically(tmp_path / "sub" / "walk_tuned.toml", "a = 1\n")
    assert path.read_text() == "a = 1\n"
    write_file_atomically(path, "a = 2\n")
    assert path.read_text() == "a = 2\n" and sorted(p.name for p in path.parent.iterdir()) == ["walk_tuned.toml"]
    with pytest.raises(OutputError, match="is a folder"):
        write_file_atomically(tmp_path, "x")


@pytest.mark.parametrize("argv, argument", [
    (["walk", "--steps", "10000000"], "--steps"),  # was a MemoryError
    (["walk", "--steps", "0"], "--steps"),
    (["passive", "--duration", "-1"], "--duration"),  # integrated backwards and exited 0
    (["passive", "--duration", "inf"], "--duration"),
    (["passive", "--duration", "nan"], "--duration"),
    (["passive", "--duration", "0"], "--duration"),
    (["drop", "--rtol", "1e-300"], "--rtol"),
    (["bench", "walk", "--walks", "0"], "--walks"),
    (["bench", "drop", "--repeats", "0"], "--repeats"),
    (["fit-trajectories", "--clearance-mm", "nan"], "--clearance-mm"),
    (["tune-walk", "--samples", "-5"], "--samples"),
    (["parameters", "--mass", "1e400"], "--mass"),
    (["synth", "--effect", "none", "--count", "0"], "--count"),
    (["fit-trajectories", "--out", ""], "--out"),  # '' meant "the default": the committed trajectories file
    (["mjcf", "--out", ""], "--out"),
    (["walk", "--steps", "1_0"], "--steps"),  # Python reads 1_0 as 10
    (["passive", "--duration", "1_0"], "--duration"),
])
def test_cli_numbers_are_range_checked_before_any_work(argv, argument, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {argument}:" in err and "Traceback" not in err


def test_cli_bad_output_paths_are_one_line_before_the_work(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    start = time.perf_counter()
    # tune-walk used to run its whole search and then fail on the --out path
    assert main(["tune-walk", "--samples", "600", "--out", str(tmp_path / "file" / "tuned.toml")]) == 2
    assert main(["walk", "--out", str(tmp_path / "file")]) == 2
    assert main(["mjcf", "--out", str(tmp_path)]) == 2
    assert time.perf_counter() - start < 5.0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"gaitsim: {tmp_path / 'file' / 'tuned.toml'}: {tmp_path / 'file'} is a file, not a folder",
                   f"gaitsim: {tmp_path / 'file'}: is a file, not a folder; give --out a folder",
                   f"gaitsim: {tmp_path}: is a folder; give a file name"]


def test_walk_without_animation_leaves_no_gif_of_the_previous_run(tmp_path, capsys):
    out = tmp_path / "walk"
    assert main(["walk", "--steps", "1", "--out", str(out)]) in (0, 1)
    assert (out / "walk.gif").exists()
    assert main(["walk", "--steps", "1", "--no-animation", "--out", str(out)]) in (0, 1)
    assert not (out / "walk.gif").exists()
    manifest = _consistent(out)
    assert manifest["command"].startswith("gaitsim walk --steps 1 --no-animation") and manifest["arguments"]["steps"] == 1


def test_a_fifo_or_device_is_never_replaced_by_a_file(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match="pipe: is not a regular file"):
        write_file_atomically(fifo, "x")
    assert main(["mjcf", "--out", str(fifo)]) == 2
    assert not fifo.is_file()


def test_an_output_folder_holding_an_input_is_refused(tmp_path):
    target = _run(tmp_path / "rec", {"stance.csv": "1"})
    with pytest.raises(OutputError, match="holds the input"):
        with output_folder(target, inputs=[target / "stance.csv"]):
            pass
    assert (target / "stance.csv").read_text() == "1"


def test_an_output_inside_another_runs_folder_is_refused(tmp_path):
    outer = _run(tmp_path / "rec", {"stance.csv": "1"})
    with pytest.raises(OutputError, match="is inside .*rec, the output of another run"):
        _run(outer / "fit", {"a.json": "{}"})
    _consistent(outer)


def test_synth_refuses_keys_inside_the_recordings(tmp_path, capsys):
    out = tmp_path / "cases"
    assert main(["synth", "--effect", "none", "--out", str(out), "--keys", str(out / "keys")]) == 2
    assert "neither folder inside the other" in capsys.readouterr().err
    assert not out.exists()
