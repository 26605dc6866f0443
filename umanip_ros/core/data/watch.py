"""Following a recording session: the complete bags of a folder, each read once.

The relay moves a demonstration's bag into the session folder only once the bag is closed, and
``ros2 bag record`` writes ``metadata.yaml`` as it closes, so a bag that appears there is
normally complete.  Anybody may put bags there, though, and a copy in progress is not complete:
so a bag counts once it has stood unchanged (the same files, sizes, modification times and
inodes) over two polls.  Each bag is read once; one that changes afterwards (the relay
discarded the last demonstration and recorded the next under its name) is read again, and one
that disappears is dropped.  A bag that cannot be read is reported once, with the reader's
message (which names the file), and skipped until it changes.  The watcher lists, stats and
reads; it never writes, moves or deletes anything.
"""

from dataclasses import dataclass, field
import logging
import os
from pathlib import Path

from umanip_ros.core.data import bag_reader
from umanip_ros.core.data.dataset import concatenate
from umanip_ros.core.data.schema import (
    BagSource, DEFAULT_ACTION, DEFAULT_STATE, field_columns, POSE_FIELDS, TWIST_FIELDS)
from umanip_ros.core.errors import ConfigError, UmanipError

_LOG = logging.getLogger(__name__)


@dataclass
class SessionState:
    """What the session folder holds at one poll.

    Attributes
    ----------
    bags : list of pathlib.Path
        The readable complete bags, sorted (the order ``find_bags`` gives the curator).
    datasets : list of Dataset
        The samples of each of ``bags``.
    added, removed : list of pathlib.Path
        Bags read (or read again) at this poll, and bags gone since the previous one.
    pending : list of pathlib.Path
        Bags new or changed since the previous poll: counted once they stand still.
    failed : list of (pathlib.Path, str)
        Bags found unreadable at this poll, with the reason (each reported once).
    skipped : dict
        Every unreadable bag now in the folder: path -> reason.
    """

    bags: list = field(default_factory=list)
    datasets: list = field(default_factory=list)
    added: list = field(default_factory=list)
    removed: list = field(default_factory=list)
    pending: list = field(default_factory=list)
    failed: list = field(default_factory=list)
    skipped: dict = field(default_factory=dict)

    @property
    def changed(self):
        """Whether the readable data differ from the previous poll's."""
        return bool(self.added or self.removed)

    def dataset(self):
        """All readable bags' samples as one dataset (demonstrations in bag order), or None."""
        return concatenate(self.datasets) if self.datasets else None


@dataclass
class _Bag:
    signature: tuple
    dataset: object = None
    error: str = None


def signature(path):
    """What changes when a bag is written, replaced or copied: its files' names, sizes,
    modification times and inodes (a directory's own files; rosbag2 directories are flat)."""
    path = Path(path)
    try:
        if path.is_dir():
            with os.scandir(path) as entries:
                stats = sorted((e.name, e.stat()) for e in entries if e.is_file())
        else:
            stats = [(path.name, path.stat())]
    except OSError:
        return None  # it went while being listed: not complete
    return tuple((name, s.st_size, s.st_mtime_ns, s.st_ino) for name, s in stats)


class SessionWatcher:
    """The complete bags of ``session_dir`` and their samples, updated at each :meth:`poll`.

    Parameters
    ----------
    session_dir : path
        The folder the bags appear in (it need not exist yet: the relay makes it with its first
        demonstration).
    state_names, action_names : sequence of str
        The fields each bag is read with (see ``bag_reader.read_dataset``).
    source : BagSource, optional
        Where the samples are in a bag (default: the schema's topics).
    skip : sequence of str
        Subfolders that hold no bags (e.g. the coach's pictures); never searched.
    read : callable, optional
        ``read(path)`` -> Dataset, in place of ``bag_reader.read_dataset`` (tests).
    """

    def __init__(self, session_dir, state_names=DEFAULT_STATE, action_names=DEFAULT_ACTION,
                 source=None, skip=(), read=None):
        self.session_dir = Path(os.path.expanduser(str(session_dir))).absolute()
        if self.session_dir.exists() and not self.session_dir.is_dir():
            raise ConfigError(f"parameter 'session_dir': {self.session_dir} is a file; expected "
                              'the folder a recording session is written into')
        field_columns(state_names, POSE_FIELDS, 'state_names')
        field_columns(action_names, TWIST_FIELDS, 'action_names')
        source = source or BagSource()
        self._read = read or (lambda path: bag_reader.read_dataset(
            [path], state_names=state_names, action_names=action_names, source=source))
        self.skip = tuple(skip)
        self._seen = {}    # path -> signature at the previous poll
        self._bags = {}    # path -> _Bag: every settled bag, read once

    def _listing(self):
        if not self.session_dir.is_dir():
            return {}
        found = {}
        for path, _ in bag_reader.bag_candidates(self.session_dir, self.skip):
            sig = signature(path)
            if sig:
                found[path.resolve()] = sig
        return found

    def changed_since_poll(self):
        """Whether the folder differs from what the last :meth:`poll` saw (cheap: no reading)."""
        return self._listing() != self._seen

    def poll(self):
        """List the folder, read the bags that have settled since the last poll; a
        :class:`SessionState`."""
        now = self._listing()
        state = SessionState()
        for path in sorted(set(self._bags) - set(now)):
            if self._bags.pop(path).dataset is not None:
                state.removed.append(path)
        for path, sig in sorted(now.items()):
            known = self._bags.get(path)
            if self._seen.get(path) != sig:
                state.pending.append(path)  # new, or still being written
                continue
            if known is not None and known.signature == sig:
                continue  # read already
            if known is not None and known.dataset is not None:
                state.removed.append(path)  # replaced: its old samples go
            self._bags[path] = bag = self._read_once(path, sig)
            if bag.error is None:
                state.added.append(path)
            else:
                state.failed.append((path, bag.error))
        self._seen = now
        for path, bag in sorted(self._bags.items()):
            if bag.error is None:
                state.bags.append(path)
                state.datasets.append(bag.dataset)
            else:
                state.skipped[path] = bag.error
        return state

    def _read_once(self, path, sig):
        try:
            return _Bag(sig, self._read(path))
        except UmanipError as err:
            return _Bag(sig, error=str(err))
        except Exception as err:
            # A bug in the reader must not stop the session: this bag is reported and skipped.
            _LOG.exception('%s: unexpected error while reading', path)
            return _Bag(sig, error=f'{path}: unexpected error while reading: {err!r}')
