"""``theodolite-bag`` suggests ``theodolite-bag recover`` only where that command then
rebuilds the bag: for each folder without metadata.yaml (or .mcap without a footer),
the hint is given exactly when recovery succeeds, and after it the bag reads."""

from __future__ import annotations

import os

import pytest
from mcap.writer import Writer
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64

from theodolite_bag import bag_tool
from theodolite_bag.writer import BagWriter

HINT = "theodolite-bag recover"


def _ros2_writer(path, profile="ros2", messages=1):
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile=profile, library="test")
        schema = w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n")
        ch = w.register_channel("/x", "cdr", schema)
        for i in range(messages):
            w.add_message(ch, 1 + i, serialize_message(Float64(data=1.0)), 1 + i)
        w.finish()


def _killed(folder, messages=20):
    """What a recorder killed mid-run leaves: flushed chunks, no footer, no metadata.yaml."""
    w = BagWriter(folder, background_flush=False)
    ch = w.add_topic("/x", "std_msgs/msg/Float64", [])
    for i in range(messages):
        w.write(ch, serialize_message(Float64(data=float(i))), 1_797_000_000_000_000_000 + i)
    w.flush()
    return w


def _make(kind: str, folder):
    folder.mkdir()
    mcap = folder / f"{folder.name}_0.mcap"
    if kind == "random":
        mcap.write_bytes(os.urandom(5000))
    elif kind == "magic-then-noise":
        mcap.write_bytes(b"\x89MCAP0\r\n" + os.urandom(3000))
    elif kind == "other-profile":
        _ros2_writer(mcap, profile="")
    elif kind == "no-message":
        _ros2_writer(mcap, messages=0)
    elif kind == "complete-without-metadata":
        _ros2_writer(mcap)
    elif kind == "killed":
        folder.rmdir()
        _killed(folder)
    return folder


def _tool(capsys, *argv) -> tuple[int, str]:
    code = bag_tool.main([*map(str, argv)])
    out = capsys.readouterr()
    return code, out.err


RECOVERABLE = {"complete-without-metadata", "killed"}


@pytest.mark.parametrize(
    "kind",
    [
        "random",
        "magic-then-noise",
        "other-profile",
        "no-message",
        "complete-without-metadata",
        "killed",
    ],
)
def test_recover_is_hinted_exactly_where_it_works(tmp_path, capsys, kind):
    folder = _make(kind, tmp_path / "bag")
    code, err = _tool(capsys, "info", folder)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code != 0 and len(lines) == 1, err
    hinted = HINT in lines[0]
    code, err = _tool(capsys, "recover", folder)
    recovered = code == 0
    assert hinted == recovered, (kind, lines[0], err)
    assert recovered == (kind in RECOVERABLE), (kind, err)
    if recovered:
        code, err = _tool(capsys, "info", folder)
        assert code == 0, err
    else:
        # the refusal names the problem, and says nothing it cannot keep
        assert HINT not in err and err.strip(), err
        assert not (folder / "metadata.yaml").exists()


def test_a_bare_mcap_without_footer_is_hinted_only_when_recoverable(tmp_path, capsys):
    _killed(tmp_path / "k")
    code, err = _tool(capsys, "info", tmp_path / "k" / "k_0.mcap")
    assert code != 0 and HINT in err and "footer" in err, err
    noise = tmp_path / "n"
    noise.mkdir()
    (noise / "n_0.mcap").write_bytes(b"\x89MCAP0\r\n" + os.urandom(3000))
    code, err = _tool(capsys, "info", noise / "n_0.mcap")
    assert code != 0 and HINT not in err and "footer" in err, err


def test_a_foreign_metadata_yaml_is_hinted_to_a_new_folder_where_that_works(tmp_path, capsys):
    # a killed recording whose folder holds another bag's metadata.yaml: in place,
    # recovery would overwrite that; into a new folder with -o it works, as it says
    _killed(tmp_path / "k")
    (tmp_path / "k" / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  relative_file_paths: [other_0.mcap]\n"
    )
    code, err = _tool(capsys, "info", tmp_path / "k")
    assert code != 0 and "-o" in err and "other_0.mcap" in err, err
    code, err = _tool(capsys, "recover", tmp_path / "k")
    assert code != 0 and "-o" in err, err
    code, err = _tool(capsys, "recover", tmp_path / "k", "-o", tmp_path / "new")
    assert code == 0, err
    assert _tool(capsys, "info", tmp_path / "new")[0] == 0
