"""
rosbag2 bags without the ros2 CLI: open, check, read and write them (``rosbags``).

``ros2 bag record`` and ``ros2 bag play`` serve a full ROS 2 install; this module (with
``skin_reflex.clients.bag_session`` for the DDS side) serves the PyPI install, where they do
not exist. Bags are directories of ``metadata.yaml`` plus mcap or sqlite3 storage, and
the messages stay CDR bytes, as rosbag2 keeps them.

Reading checks the bag against its own metadata: a bag whose storage yields fewer
messages on a topic than ``metadata.yaml`` counts (for instance when the QoS strings of
the two differ and the reader cannot match the topics) is an error that names the
topic and both counts, never a silently short replay.
"""

from pathlib import Path
import re

from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import (Qos, QosDurability, QosHistory, QosLiveliness,
                                      QosReliability, QosTime)
from rosbags.typesys import get_typestore, Stores

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}


class BagError(RuntimeError):
    """A bag that cannot be opened, read or written; the message says why."""


def one_line(err):
    """Return an error's message on one line (a YAML error's position kept, its excerpt not)."""
    text = str(err)
    first = text.strip().splitlines()[0] if text.strip() else type(err).__name__
    where = re.search(r'line (\d+), column (\d+)', text)
    if where and where.group(0) not in first:
        first += f' (metadata.yaml {where.group(0)})'
    return first


class BagReader:
    """An open bag: its topics with types and counts, and its messages in time order."""

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f'no bag at {self.path}')
        if not (self.path / 'metadata.yaml').is_file():
            raise BagError(f'{self.path} is not a rosbag2 bag (no metadata.yaml)')
        try:
            self.reader = Reader(self.path)
            self.reader.open()
        except (ReaderError, OSError, ValueError, KeyError) as err:
            raise BagError(f'cannot open the bag {self.path}: {one_line(err)}') from None
        for c in self.reader.connections:
            if not isinstance(c.msgcount, int) or isinstance(c.msgcount, bool) \
                    or c.msgcount < 0:
                self.reader.close()
                raise BagError(f'{self.path}/metadata.yaml: the message_count of {c.topic} '
                               f'is {c.msgcount!r}, not a count')

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self.reader.is_open:
            self.reader.close()

    def topics(self):
        """Return {topic: (message type, message count in metadata.yaml)}."""
        topics = {}
        for c in self.reader.connections:
            _, count = topics.get(c.topic, (c.msgtype, 0))
            topics[c.topic] = (c.msgtype, count + c.msgcount)
        return topics

    def latched(self, topic):
        """
        Return True when every publisher the topic was recorded from was transient local.

        The recorder's rule (``bag_session.recording_qos``) and the README's: a topic one
        volatile publisher had is played volatile.
        """
        profiles = [q for c in self.reader.connections if c.topic == topic
                    for q in c.ext.offered_qos_profiles]
        return bool(profiles) and all(q.durability == QosDurability.TRANSIENT_LOCAL
                                      for q in profiles)

    def duration_s(self):
        return self.reader.duration * 1e-9

    def check_topics(self, topics):
        """Raise BagError naming the topics the bag does not have."""
        known = self.topics()
        unknown = sorted(set(topics) - set(known))
        if unknown:
            raise BagError(f'{self.path} has no topic {", ".join(unknown)} '
                           f'(it has {sorted(known)})')

    def messages(self, topics=None):
        """
        Yield (topic, message type, timestamp ns, CDR bytes) in time order.

        Raises BagError at the end if a topic gave fewer messages than its metadata counts.
        """
        self.check_topics(topics or ())
        known = self.topics()
        connections = [c for c in self.reader.connections if not topics or c.topic in topics]
        read = dict.fromkeys({c.topic for c in connections}, 0)
        try:
            for c, stamp_ns, data in self.reader.messages(connections=connections):
                read[c.topic] += 1
                yield c.topic, c.msgtype, stamp_ns, data
        except (ReaderError, OSError, ValueError) as err:
            raise BagError(f'cannot read the bag {self.path}: {err}') from None
        short = {t: (known[t][1], n) for t, n in read.items() if n < known[t][1]}
        if short:
            details = ', '.join(f'{t}: {n} of {m}' for t, (m, n) in sorted(short.items()))
            raise BagError(f'{self.path}: the storage gave fewer messages than metadata.yaml '
                           f'counts ({details}); the metadata does not match the storage '
                           '(QoS or type strings differ?): the bag needs re-indexing '
                           '(ros2 bag reindex)')

    def check(self):
        """Read every message; return {topic: count}, or raise BagError saying what is wrong."""
        counts = dict.fromkeys(self.topics(), 0)
        for topic, _, _, _ in self.messages():
            counts[topic] += 1
        return counts


def refuse_existing(path):
    """Raise BagError if something is at path already: a bag is never written over."""
    if Path(path).exists():
        raise BagError(f'{path} exists already: a bag is never written over')


class BagWriter:
    """A new bag (the directory must not exist yet); messages go in as CDR bytes."""

    def __init__(self, path, storage='mcap'):
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f'unknown storage {storage!r}, expected one of {sorted(STORAGES)}')
        refuse_existing(self.path)
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        try:
            self.writer.open()
        except (WriterError, OSError) as err:
            raise BagError(f'cannot write the bag {self.path}: {err}') from None
        self.connections = {}
        self.counts = {}

    def add_topic(self, topic, msgtype, reliable=True, latched=False):
        """
        Declare a topic (type as 'pkg/msg/Name') before writing its messages.

        reliable and latched (transient local) are stored as the topic's offered QoS, so
        that a player can offer the same.
        """
        if msgtype not in self.typestore.types:
            raise BagError(f'{topic}: message type {msgtype} is not a ROS 2 Jazzy type the '
                           'bag writer knows')
        never = QosTime(0x7FFFFFFF, 0xFFFFFFFF)
        qos = Qos(QosHistory.KEEP_LAST, 1,
                  QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
                  QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
                  never, never, QosLiveliness.AUTOMATIC, never, False)
        self.connections[topic] = self.writer.add_connection(
            topic, msgtype, typestore=self.typestore, offered_qos_profiles=[qos])
        self.counts[topic] = 0

    def write(self, topic, stamp_ns, data):
        self.writer.write(self.connections[topic], int(stamp_ns), bytes(data))
        self.counts[topic] += 1

    def close(self):
        self.writer.close()
