"""``theodolite-record``: record a running graph to a rosbag2 MCAP bag.

    theodolite-record [-o bags/NAME] [TOPIC ...] [--all] [--ros-args ...]

Records the given topics (relative names resolve like any node's, so
``--ros-args -r __ns:=/rig1`` records that rig) or, with ``--all`` (the default when
no topic is given), every topic that appears, plus ``/parameter_events``. Ctrl-C or
SIGTERM closes the bag properly; after SIGKILL run ``theodolite-bag recover``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from theodolite_common.node_main import EventsLoop, run
from theodolite_common.outputs import OutputError, check_new_dir

DEFAULT_DIR = Path("bags")


def _plain(text: str) -> str:
    return text.replace("``", "")


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="theodolite-record", description=_plain(__doc__.split("\n\n")[0])
    )
    p.add_argument("topics", nargs="*", help="topics to record (default: all)")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        help="bag directory to create (default: bags/rosbag2_<date>-<time>)",
    )
    p.add_argument("-a", "--all", action="store_true", help="record every topic that appears")
    p.add_argument("--include-hidden", action="store_true", help="with --all, hidden topics too")
    p.add_argument("-x", "--exclude", help="regular expression of topics not to record")
    p.add_argument(
        "--compression",
        default="zstd",
        choices=("zstd", "lz4", "none"),
        help="MCAP chunk compression (default zstd; rosbag2 Jazzy's MCAP default is none, "
        "its zstd_fast preset compresses like this)",
    )
    p.add_argument(
        "--flush-interval",
        type=float,
        default=0.5,
        help="seconds between chunk flushes: the most a SIGKILL can lose",
    )
    p.add_argument(
        "--no-snapshot",
        action="store_true",
        help="do not write the nodes' parameters into the bag at start",
    )
    # one name per process: two nodes of the same name break each other's discovery
    p.add_argument("--node-name", default=f"theodolite_record_{os.getpid()}")
    return p.parse_args(argv)


def default_output() -> Path:
    return DEFAULT_DIR / time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


def make_node(args):
    from rclpy.node import Node

    from .recorder import Recorder

    class RecordNode(Node):
        def __init__(self):
            super().__init__(args.node_name)
            out = args.output or default_output()
            out.parent.mkdir(parents=True, exist_ok=True)
            self.recorder = Recorder(
                self,
                out,
                args.topics,
                all_topics=args.all or not args.topics,
                include_hidden=args.include_hidden,
                exclude=args.exclude,
                writer_options={
                    "compression": args.compression,
                    "flush_interval": args.flush_interval,
                },
            )
            self.get_logger().info(f"recording to {out}")
            if not args.no_snapshot:
                # give discovery a moment so the snapshot finds the nodes already running
                self._snap = self.create_timer(1.0, self._snapshot)

        def _snapshot(self):
            self.destroy_timer(self._snap)
            self.recorder.snapshot_parameters()

        def shutdown(self):
            self.recorder.close()
            counts = ", ".join(
                f"{t} {s['count']}" + (f" ({s['gaps']} gaps)" if s["gaps"] else "")
                for t, s in self.recorder.summary().items()
            )
            # print, not the logger: after SIGTERM the ROS context is already shut down
            print(
                f"theodolite-record: closed {self.recorder.writer.path}: {counts}",
                file=sys.stderr,
                flush=True,
            )

    return RecordNode()


def main(argv=None) -> int:
    from rclpy.utilities import remove_ros_args

    argv = sys.argv if argv is None else argv
    args = parse_args(remove_ros_args(argv)[1:])
    if args.output is not None:
        try:
            check_new_dir(args.output)
        except OutputError as err:
            print(f"theodolite-record: {err}", file=sys.stderr)
            return 2
    return run(lambda: make_node(args), args=argv, executor_factory=EventsLoop)


if __name__ == "__main__":
    sys.exit(main())
