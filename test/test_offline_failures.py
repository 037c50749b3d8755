"""The offline commands on bad input: one line on stderr that names the problem, exit
code not 0, and the files on disk as they were (nothing written that looks like a
result, no user file replaced or removed). Each command runs as a user runs it, the
console script in a subprocess, in a scratch folder.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64
from validators import converted_counts, doctor_errors

from theodolite_bag.writer import BagWriter

BIN = Path(sys.executable).parent
MCAP_MAGIC = b"\x89MCAP0\r\n"
SAMPLE = Path(__file__).resolve().parents[1] / "bags" / "sample"


def run(tool: str, *args, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(BIN / tool), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
    )


def snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` with its content: compared before and after."""
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def one_line_error(res: subprocess.CompletedProcess, *words: str) -> str:
    assert res.returncode != 0, res.stdout
    assert "Traceback" not in res.stderr, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def small_bag(path: Path, topic: str = "/x", close: bool = True) -> BagWriter:
    w = BagWriter(path, background_flush=False)
    ch = w.add_topic(topic, "std_msgs/msg/Float64", [])
    for i in range(20):
        w.write(ch, serialize_message(Float64(data=float(i))), 1_797_000_000_000_000_000 + i)
    if close:
        w.close()
    else:
        w.flush()  # on disk, never closed: what a killed recorder leaves
    return w


# -- recover --------------------------------------------------------------------------


@pytest.mark.parametrize("content", [b"just some text\n", os.urandom(5000)], ids=["text", "random"])
@pytest.mark.parametrize("delete", [False, True], ids=["keep", "delete-damaged"])
def test_recover_refuses_a_file_that_is_not_mcap_and_leaves_it_alone(tmp_path, content, delete):
    (tmp_path / "mine.mcap").write_bytes(content)
    before = snapshot(tmp_path)
    res = run(
        "theodolite-bag", "recover", "mine.mcap", *(["--delete-damaged"] * delete), cwd=tmp_path
    )
    one_line_error(res, "mine.mcap", "not an MCAP file")
    assert snapshot(tmp_path) == before


def test_recover_refuses_an_mcap_with_nothing_to_recover(tmp_path):
    (tmp_path / "head.mcap").write_bytes(MCAP_MAGIC + os.urandom(64))
    before = snapshot(tmp_path)
    res = run("theodolite-bag", "recover", "head.mcap", "--delete-damaged", cwd=tmp_path)
    one_line_error(res, "no complete message")
    assert snapshot(tmp_path) == before


def test_recover_never_overwrites_another_bags_metadata(tmp_path):
    small_bag(tmp_path / "bag")
    w = small_bag(tmp_path / "other", close=False)
    stray = tmp_path / "bag" / "stray.mcap"
    os.replace(w.mcap_path, stray)  # an unclosed recording dropped into a closed bag
    before = snapshot(tmp_path)
    one_line_error(run("theodolite-bag", "recover", stray, cwd=tmp_path), "metadata.yaml")
    assert snapshot(tmp_path) == before


def test_recover_into_an_existing_folder_is_refused(tmp_path):
    small_bag(tmp_path / "open", close=False)
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "notes.txt").write_text("mine")
    before = snapshot(tmp_path)
    res = run("theodolite-bag", "recover", "open", "-o", "taken", cwd=tmp_path)
    one_line_error(res, "taken", "already exists")
    assert snapshot(tmp_path) == before
    res = run("theodolite-bag", "recover", "open", "-o", "fresh", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "fresh" / "metadata.yaml").exists()


# -- wrong or empty results -----------------------------------------------------------


def test_metrics_plot_and_export_need_the_servo_topics(tmp_path):
    small_bag(tmp_path / "other")
    before = snapshot(tmp_path)
    for args in (
        ("metrics", "other"),
        ("metrics", "other", "--json"),
        ("plot", "other", "-o", "p.png"),
        ("export", "other", "-o", "e.csv"),
    ):
        res = run("theodolite-bag", *args, cwd=tmp_path)
        one_line_error(res, "no servo samples", "encoder", "controller_state")
        assert res.stdout == ""
    assert snapshot(tmp_path) == before


def test_export_of_a_missing_topic_writes_nothing_and_keeps_the_old_file(tmp_path):
    small_bag(tmp_path / "b")
    (tmp_path / "out.csv").write_text("my old export\n")
    before = snapshot(tmp_path)
    res = run("theodolite-bag", "export", "b", "--topic", "/no_such", "-o", "out.csv", cwd=tmp_path)
    one_line_error(res, "/no_such", "is not in the bag", "/x")
    assert snapshot(tmp_path) == before
    res = run("theodolite-bag", "export", "b", "--topic", "/x", "-o", "out.csv", cwd=tmp_path)
    assert res.returncode == 0 and res.stdout.strip() == "out.csv: 20 rows", res.stderr
    assert {p.name for p in tmp_path.iterdir()} == {"b", "out.csv"}  # no scratch file left


@pytest.mark.parametrize("scenarios", [["S9"], ["my_scenario.toml"], ["S1", "S5"]])
def test_reproduce_refuses_unknown_scenarios_before_writing(tmp_path, scenarios):
    (tmp_path / "my_scenario.toml").write_text("[plant]\nJ = 0.2\n")
    before = snapshot(tmp_path)
    res = run("theodolite-reproduce", "--quick", "--scenarios", *scenarios, cwd=tmp_path)
    assert res.returncode != 0 and "invalid choice" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr
    assert snapshot(tmp_path) == before and sorted(os.listdir(tmp_path)) == ["my_scenario.toml"]


def test_reproduce_by_default_writes_a_new_folder_not_the_committed_report(tmp_path):
    report = tmp_path / "docs" / "report"
    report.mkdir(parents=True)
    (report / "README.md").write_text("the committed report\n")
    res = run("theodolite-reproduce", "--quick", "--scenarios", "S1", "--no-progress", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (report / "README.md").read_text() == "the committed report\n"
    (new,) = tmp_path.glob("report-*")
    text = (new / "README.md").read_text()
    assert "A partial run (S1, quick): no summary." in text and "In short" not in text
    assert json.loads((new / "results.json").read_text())


# -- tracebacks where one line belongs ------------------------------------------------


def test_one_line_for_paths_that_cannot_be_used(tmp_path):
    small_bag(tmp_path / "b")
    (tmp_path / "b" / "b_0.mcap").rename(tmp_path / "b.bin")  # an MCAP under another name
    small_bag(tmp_path / "bag")
    (tmp_path / "afile").write_text("a regular file\n")
    before = snapshot(tmp_path)
    cases = [
        (("theodolite-bag", "info", "b.bin"), ("b.bin", ".mcap")),
        (("theodolite-bag", "plot", "bag", "-o", "afile/x.png"), ("afile", "not a folder")),
        (("theodolite-bag", "export", "bag", "-o", "afile/x.csv"), ("afile", "not a folder")),
        (("theodolite-reproduce", "--out", "afile", "--quick"), ("afile", "not a folder")),
        (("theodolite-reproduce", "--out", "/proc/report", "--quick"), ("cannot write",)),
        (("theodolite-demo", "--out", "afile/demo"), ("afile", "not a folder")),
        (("theodolite-record", "-o", "bag"), ("bag", "already exists")),
    ]
    # all at once: each only reads, and a write by any shows in the snapshot after
    with ThreadPoolExecutor(len(cases)) as pool:
        results = list(pool.map(lambda case: run(*case[0], cwd=tmp_path), cases))
    for (_cmd, words), res in zip(cases, results, strict=True):
        one_line_error(res, *words)
    assert snapshot(tmp_path) == before


def test_recovery_is_suggested_only_for_an_unclosed_recording(tmp_path):
    small_bag(tmp_path / "open", close=False)
    (tmp_path / "noise.mcap").write_bytes(os.urandom(4000))
    with open(tmp_path / "json.mcap", "wb") as f:  # a valid MCAP, but not a ROS 2 bag
        from mcap.writer import Writer

        w = Writer(f)
        w.start(profile="", library="test")
        ch = w.register_channel("/j", "json", w.register_schema("J", "jsonschema", b"{}"))
        w.add_message(ch, 1, b'{"a": 1}', 1)
        w.finish()
    with open(tmp_path / "custom.mcap", "wb") as f:  # a ROS 2 bag, one definition missing
        from mcap.writer import Writer

        w = Writer(f)
        w.start(profile="ros2", library="test")
        schema = w.register_schema("my_pkg/msg/Thing", "ros2msg", b"my_pkg/Other b\n")
        ch = w.register_channel("/thing", "cdr", schema)
        w.add_message(ch, 1, b"\x00\x01\x00\x00" + bytes(8), 1)
        w.finish()
    res = run("theodolite-bag", "export", "custom.mcap", "--topic", "/thing", cwd=tmp_path)
    line = one_line_error(res, "no definition of my_pkg/msg/Other")
    assert "recover" not in line and not (tmp_path / "custom.mcap.csv").exists()
    line = one_line_error(run("theodolite-bag", "info", "open", cwd=tmp_path), "not closed")
    assert "theodolite-bag recover open" in line
    line = one_line_error(run("theodolite-bag", "info", "open/open_0.mcap", cwd=tmp_path))
    assert "recover" in line and "footer" in line
    for name, word in (("noise.mcap", "not an MCAP file"), ("json.mcap", "ros2")):
        line = one_line_error(run("theodolite-bag", "info", name, cwd=tmp_path), word)
        assert "recover" not in line


def test_info_piped_into_head_is_not_an_error(tmp_path):
    small_bag(tmp_path / "b")
    res = subprocess.run(
        f"'{BIN / 'theodolite-bag'}' info b | head -1",
        shell=True,
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert res.stdout == "bag:       b\n" and "Traceback" not in res.stderr, res.stderr


# -- what the writer claims -----------------------------------------------------------


def test_metadata_writes_empty_custom_data_as_rosbag2_does(tmp_path):
    small_bag(tmp_path / "b")
    text = (tmp_path / "b" / "metadata.yaml").read_text()
    assert "  custom_data: ~\n" in text
    assert yaml.safe_load(text)["rosbag2_bagfile_information"]["custom_data"] is None
    help_ = run("theodolite-record", "--help", cwd=tmp_path).stdout
    assert "like rosbag2" not in help_ and "default is none" in " ".join(help_.split())


def test_every_bag_the_writer_makes_passes_the_mcap_validator(tmp_path):
    small_bag(tmp_path / "plain")
    BagWriter(tmp_path / "no_topics").close()
    w = BagWriter(tmp_path / "silent_topic")
    w.add_topic("/never", "std_msgs/msg/Float64", [])  # subscribed, nothing came
    w.close()
    w = small_bag(tmp_path / "late_topic", close=False)
    w.add_topic("/late", "std_msgs/msg/Float64", [])  # after the last chunk was written
    w.close()
    small_bag(tmp_path / "killed", close=False)
    assert run("theodolite-bag", "recover", "killed", cwd=tmp_path).returncode == 0
    names = ("plain", "no_topics", "silent_topic", "late_topic", "killed")
    # the validators at once (each reads one bag; the converts write beside them only)
    with ThreadPoolExecutor(len(names) + 2) as pool:
        errors = pool.map(lambda name: doctor_errors(tmp_path / name / f"{name}_0.mcap"), names)
        late = pool.submit(converted_counts, tmp_path / "late_topic", tmp_path)
        killed = pool.submit(converted_counts, tmp_path / "killed", tmp_path)
        for name, found in zip(names, errors, strict=True):
            assert found == [], name
        assert late.result() == {"/x": 20, "/late": 0}
        assert killed.result() == {"/x": 20}


@pytest.mark.skipif(not (SAMPLE / "metadata.yaml").exists(), reason="no bags/sample")
def test_sample_bag_is_not_touched_by_a_failing_recover(tmp_path):
    # the committed bag is complete: recover says so and changes nothing
    before = snapshot(SAMPLE)
    res = run("theodolite-bag", "recover", SAMPLE, cwd=tmp_path)
    assert res.returncode == 0 and "nothing to recover" in res.stdout
    assert snapshot(SAMPLE) == before
