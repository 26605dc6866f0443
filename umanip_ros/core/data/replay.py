"""Playing a recorded bag back: its messages in time order, with their original timing.

``ros2 bag play`` is not available without a ROS install, so the replay node uses this module.
:class:`BagPlayback` reads one bag with rosbags (MCAP or sqlite3, a bag folder or a single
storage file) and yields the messages of the selected topics in log-time order as raw CDR bytes,
exactly as they were recorded, so any message type can be sent on unchanged (nothing is decoded:
types this package does not know play too).  :class:`Playback` turns the log times into send
times relative to the start of the playback: message ``i`` is due ``(t_i - t_0) / rate`` seconds
after the first.  With ``loop``, pass ``k`` is shifted by ``k`` times the loop period, which is
the bag's span plus one mean message interval (divided by ``rate``), so a steady stream stays
steady across the seam; a bag of a single message repeats once a second (divided by ``rate``).
:class:`umanip_ros.core.pacing.Pacer` turns the due times into waits.  Nothing here knows about
ROS: the node publishes.
"""

from dataclasses import dataclass

from rosbags.rosbag2 import Reader

from umanip_ros.core import checks
from umanip_ros.core.data import bag_reader
from umanip_ros.core.data.schema import typestore
from umanip_ros.core.errors import BagFormatError, ConfigError


@dataclass(frozen=True)
class Message:
    """One recorded message: log time (ns), topic, type (``pkg/msg/Name``) and CDR bytes."""

    t_ns: int
    topic: str
    msgtype: str
    data: bytes


class BagPlayback:
    """The messages of one bag, restricted to some topics.

    Parameters
    ----------
    path : path
        A bag directory (holding ``metadata.yaml``), or a folder holding exactly one.
    topics : sequence of str, optional
        Topics to play; None or empty plays every topic of the bag.

    Attributes
    ----------
    path : pathlib.Path
        The bag directory.
    topics : dict of str to str
        The selected topics and their message types.
    counts : dict of str to int
        Messages per selected topic.
    start_ns, end_ns : int
        Log times of the first and last selected message.
    foreign : list of str
        Selected topics whose message definition in the bag is not the ROS 2 Jazzy one (their
        bytes would be misread by a Jazzy subscriber); empty for the bags this package writes.

    Raises
    ------
    BagFormatError
        Not a bag, several bags, unreadable, or no message on the selected topics.
    ConfigError
        A selected topic is not in the bag.
    """

    def __init__(self, path, topics=None):
        bags = bag_reader.find_bags(path)
        if len(bags) != 1:
            raise BagFormatError(f'{path}: holds {len(bags)} bags ({bags[0].name} .. '
                                 f'{bags[-1].name}); name one bag directory to replay')
        self.path = bags[0]
        wanted = list(dict.fromkeys(topics or ()))
        ts = typestore()
        bag_reader.checked_metadata(self.path)
        try:
            with Reader(self.path) as reader:
                connections = list(reader.connections)
        except bag_reader.READ_ERRORS as err:
            raise bag_reader.read_error(self.path, err) from err
        available = sorted({c.topic for c in connections})
        missing = [t for t in wanted if t not in available]
        if missing:
            raise ConfigError(f"parameter 'topics': {missing} not in {self.path}; it has "
                              f'{available}')
        selected = [c for c in connections if not wanted or c.topic in wanted]
        self.topics = {}
        for conn in selected:
            known = self.topics.setdefault(conn.topic, conn.msgtype)
            if known != conn.msgtype:
                raise BagFormatError(f'{self.path}: topic {conn.topic} has two types, {known} '
                                     f'and {conn.msgtype}; replay needs one type per topic')
        self.counts = {t: sum(c.msgcount for c in selected if c.topic == t) for t in self.topics}
        if not sum(self.counts.values()):
            raise BagFormatError(f'{self.path}: no messages on {sorted(self.topics)}; nothing '
                                 'to replay')
        self.foreign = sorted({c.topic for c in selected if not _is_jazzy(c, ts)})
        self._topic_set = set(self.topics)
        stamps = [m.t_ns for m in self._first_and_last()]
        self.start_ns, self.end_ns = stamps[0], stamps[-1]

    @property
    def message_count(self):
        return sum(self.counts.values())

    def messages(self):
        """Yield every selected :class:`Message` in log-time order (the bag is read lazily)."""
        try:
            with Reader(self.path) as reader:
                conns = [c for c in reader.connections if c.topic in self._topic_set]
                for conn, t_ns, data in reader.messages(connections=conns):
                    yield Message(int(t_ns), conn.topic, conn.msgtype, bytes(data))
        except bag_reader.READ_ERRORS as err:
            raise bag_reader.read_error(self.path, err) from err

    def _first_and_last(self):
        first = last = None
        for message in self.messages():
            if first is None:
                first = message
            last = message
        return first, last


def _is_jazzy(conn, ts):
    if not conn.digest:
        return True  # old bags carry no hash; the reader took the Jazzy definition
    try:
        return conn.digest == ts.hash_rihs01(conn.msgtype)
    except (KeyError, ValueError, TypeError, AttributeError):
        return False


class Playback:
    """When to send each message of a :class:`BagPlayback`.

    Parameters
    ----------
    source : BagPlayback
        Or anything with ``messages()``, ``start_ns``, ``end_ns`` and ``message_count``.
    rate : float
        Speed factor: 2.0 plays twice as fast, 0.5 at half speed.
    loop : bool
        Start again after the last message, forever.
    """

    def __init__(self, source, rate=1.0, loop=False):
        self.source = source
        self.rate = checks.positive(rate, 'rate')
        self.loop = bool(loop)
        span_ns = source.end_ns - source.start_ns
        n = source.message_count
        interval_ns = span_ns / (n - 1) if n > 1 and span_ns > 0 else 1e9
        #: Seconds between the starts of two passes of a loop.
        self.period_s = (span_ns + interval_ns) / 1e9 / self.rate
        #: Seconds from the first to the last message of one pass.
        self.duration_s = span_ns / 1e9 / self.rate

    def due_s(self, t_ns, loop_pass=0):
        """Seconds after the start of playback at which a message logged at ``t_ns`` is due."""
        return loop_pass * self.period_s + (t_ns - self.source.start_ns) / 1e9 / self.rate

    def events(self):
        """Yield ``(due_s, message)`` in send order; endless with ``loop``."""
        loop_pass = 0
        while True:
            for message in self.source.messages():
                yield self.due_s(message.t_ns, loop_pass), message
            loop_pass += 1
            if not self.loop:
                return
