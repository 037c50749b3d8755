"""Recording the servo loop to rosbag2-compatible MCAP bags, and reading them back.

- :mod:`.recorder`: the recorder node; :mod:`.record_tool`: ``theodolite-record``
- :mod:`.writer`: :class:`BagWriter`, raw CDR in, a bag ``ros2 bag`` accepts out
- :mod:`.schemas`, :mod:`.qos_yaml`: schema text, type hashes, QoS as rosbag2 stores them
- :mod:`.reader`: :class:`Bag`, decoding with ``rosbags``
- :mod:`.recover`: rebuild a bag whose writer was killed
- :mod:`.streams`, :mod:`.episodes`: this project's streams and tuning episodes as SI arrays
- :mod:`.plot`, :mod:`.export`, :mod:`.bag_tool`: ``theodolite-bag`` and what it draws and writes
"""

from .writer import BagWriter

__all__ = ["BagWriter"]
