"""rosbag2-compatible MCAP bags: writing (pure Python), reading, recovery.

- :mod:`.writer`: :class:`BagWriter`, raw CDR in, a bag ``ros2 bag`` accepts out
- :mod:`.schemas`, :mod:`.qos`: schema text, type hashes, QoS as rosbag2 stores them
- :mod:`.reader`: :class:`Bag`, decoding with ``rosbags``
- :mod:`.recover`: rebuild a bag whose writer was killed
- :mod:`.episodes`: this project's streams and tuning episodes as SI arrays
"""

from .writer import BagWriter

__all__ = ["BagWriter"]
