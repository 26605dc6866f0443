"""Recording demonstrations: one bag per demonstration in a session folder, never half-written.

A session is a folder ``<output_dir>/<session>/`` with one bag per demonstration, ``demo_000``,
``demo_001``, ...  A demonstration in progress is written to
``<output_dir>/.recording/<session>/demo_NNN`` and moved into the session folder only once its bag
is closed (``metadata.yaml`` written, files flushed to disk), so the session folder only ever holds
complete, readable bags: a crash (``kill -9``, power loss) costs at most the demonstration in
progress.  That one is lost: rosbags' writer keeps a bag's messages in memory until 1 MiB has
gathered (about a minute of a demonstration) and writes its index when it closes, so what a crash
leaves in ``.recording/`` is an empty or truncated file, which the bag reader skips with a
warning.  All disk work happens in one writer thread fed by a queue; the calls a
node makes on its control path only append to that queue and never wait for the disk.  The
space mouse's button gestures (``umanip_ros.core.teleop.spacenav.ButtonGestures``: start, stop,
discard) map onto the session through :meth:`RecordingSession.apply`.
"""

from concurrent.futures import Future
from dataclasses import dataclass, field
import os
from pathlib import Path
import queue
import re
import shutil
import threading
import time

from umanip_ros.core.data.bag_writer import DemoBagWriter
from umanip_ros.core.data.schema import (
    COMMAND_TOPIC, DEFAULT_STORAGE, POSE_TOPIC, POSE_TYPE, storage_plugin, typestore)
from umanip_ros.core.errors import BagFormatError, ConfigError, UmanipError
from umanip_ros.core.teleop.spacenav import GESTURE_DISCARD, GESTURE_START, GESTURE_STOP

DEMO_PREFIX = 'demo_'
#: The writer thread's pause between batches (s): what a stop waits more, at most.
BATCH_PAUSE_S = 0.05
RECORDING_DIR = '.recording'
_DEMO_NAME = re.compile(r'^demo_(\d+)$')
_SESSION_NAME = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.-]*$')


@dataclass
class Outcome:
    """What a start / stop / discard request did.

    Attributes
    ----------
    ok : bool
        The request was carried out.
    message : str
        One line for the log or a service response.
    done : concurrent.futures.Future or None
        Completed by the writer thread once the disk work is finished: a :class:`DemoInfo`
        (stop, discard) or an exception (:class:`UmanipError`) if it failed.
    """

    ok: bool
    message: str
    done: Future = None

    def reply(self):
        """``(ok, message)`` once :attr:`done` is (the writer's report of the finished bag), or
        at once when there is nothing to wait for; a failed or unfinished bag is not ok."""
        if not self.ok or self.done is None:
            return self.ok, self.message
        try:
            return True, str(self.done.result(timeout=0))
        except (UmanipError, OSError, TimeoutError) as err:
            return False, f'{self.message}; {err}'


@dataclass
class DemoInfo:
    """A demonstration bag the writer thread has finished (closed, or deleted when discarded)."""

    name: str
    path: Path
    commands: int = 0
    poses: int = 0
    discarded: bool = False

    def __str__(self):
        if self.discarded:
            return f'{self.name} discarded ({self.path} deleted)'
        return f'{self.name} recorded: {self.commands} commands, {self.poses} poses in {self.path}'


@dataclass
class _Demo:
    name: str
    index: int
    partial: Path
    final: Path
    commands: int = 0
    poses: int = 0
    started: float = field(default_factory=time.monotonic)


def default_session_name(now=None):
    """``session_YYYYmmdd_HHMMSS`` in local time."""
    return time.strftime('session_%Y%m%d_%H%M%S', time.localtime(now))


class RecordingSession:
    """One recording session: demonstration bags under ``<output_dir>/<session>/``.

    Parameters
    ----------
    output_dir : path
        Parent folder of the sessions (created if needed).
    session : str, optional
        The session folder's name; default :func:`default_session_name`.  An existing session
        is continued after its last ``demo_NNN``.
    storage : str
        ``'mcap'`` (default) or ``'sqlite3'``.
    log : callable, optional
        ``log(level, line)`` with level ``'info'``, ``'warn'`` or ``'error'``; called from the
        caller's thread and from the writer thread.
    offered_qos : callable, optional
        ``offered_qos()``: per topic, the QoS profiles its publishers offer
        (``schema.qos_profile`` dicts), asked as each bag is opened and written into it, as
        rosbag2 does; topics it leaves out get ``schema.OFFERED_QOS``.

    Notes
    -----
    :meth:`record_command` and :meth:`record_pose` are cheap and never block: they put the
    message on the writer thread's queue while a demonstration is in progress and do nothing
    otherwise.  All methods are thread-safe.  :meth:`close` ends the demonstration in progress as
    a complete one and stops the writer thread; call it on shutdown.
    """

    def __init__(self, output_dir, session=None, storage=DEFAULT_STORAGE, log=None,
                 offered_qos=None):
        self._log = log or (lambda level, line: None)
        self._offered_qos = offered_qos or dict
        storage_plugin(storage)
        # Built now, not by the writer thread as the first demonstration starts: that takes
        # the interpreter lock for a good tenth of a second, while the relay's inputs wait.
        typestore()
        self.storage = storage
        name = default_session_name() if not session else str(session)
        if not _SESSION_NAME.match(name):
            raise ConfigError(f'parameter \'session\' must be a folder name (letters, digits, '
                              f'_ . -), got {name!r}')
        self.name = name
        self.output_dir = Path(os.path.expanduser(str(output_dir))).absolute()
        self.path = self.output_dir / name
        self.partial_dir = self.output_dir / RECORDING_DIR / name
        # The session folder itself is made with its first demonstration: a relay started and
        # stopped without recording leaves no empty session behind.
        try:
            self.output_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ConfigError(f'parameter \'output_dir\': cannot create {self.output_dir} '
                              f'({err})') from err
        if not os.access(self.output_dir, os.W_OK | os.X_OK):
            raise ConfigError(f'parameter \'output_dir\': {self.output_dir} is not writable')
        names = os.listdir(self.path) if self.path.is_dir() else []
        existing = sorted(int(m.group(1)) for m in map(_DEMO_NAME.match, names) if m)
        self._next = existing[-1] + 1 if existing else 0
        self.completed = [f'{DEMO_PREFIX}{i:03d}' for i in existing]
        if self.partial_dir.is_dir():
            left = sorted(p.name for p in self.partial_dir.iterdir())
            if left:
                self._log('warn', f'{self.partial_dir} holds unfinished recordings {left} of an '
                                  'earlier run that did not shut down: those demonstrations are '
                                  'lost (a bag reaches the disk when its demonstration stops); '
                                  'curation skips them; delete them')
        self._lock = threading.Lock()
        self._demo = None
        self._deletable = None
        self._queue = queue.SimpleQueue()
        self._closed = False
        # A daemon thread: a writer stuck on a dead disk must not keep the process alive.
        self._writer = threading.Thread(target=self._write_loop, name='demo-writer', daemon=True)
        self._writer.start()

    # -- state --------------------------------------------------------------------------------

    @property
    def recording(self):
        """The name of the demonstration in progress, or None."""
        demo = self._demo
        return demo.name if demo is not None else None

    def counts(self):
        """``(commands, poses)`` queued for the demonstration in progress (zeros if none)."""
        demo = self._demo
        return (demo.commands, demo.poses) if demo is not None else (0, 0)

    # -- requests -----------------------------------------------------------------------------

    def start(self):
        """Begin the next demonstration."""
        with self._lock:
            if self._closed:
                return Outcome(False, 'the recording session is closed')
            if self._demo is not None:
                return Outcome(False, f'already recording {self._demo.name}')
            index = self._next
            while True:
                name = f'{DEMO_PREFIX}{index:03d}'
                final, partial = self.path / name, self.partial_dir / name
                if not final.exists() and not partial.exists():
                    break
                index += 1
            self._demo = _Demo(name, index, partial, final)
            self._next = index + 1
            self._queue.put(('open', self._demo))
        return Outcome(True, f'recording {name} (bag written to {final} when it stops)')

    def stop(self):
        """End the demonstration in progress; its bag moves into the session folder."""
        with self._lock:
            demo = self._demo
            if demo is None:
                return Outcome(False, 'not recording; nothing to stop')
            self._demo = None
            done = Future()
            self._queue.put(('close', demo, done))
            self.completed.append(demo.name)
            self._deletable = demo
        return Outcome(True, f'stopped {demo.name} after {time.monotonic() - demo.started:.1f} s '
                             f'({demo.commands} commands, {demo.poses} poses)', done)

    def discard(self):
        """Throw away the demonstration in progress or, if none is, the last one recorded.

        Only the last demonstration recorded by this session object can be discarded, once; its
        number is used again by the next one.
        """
        with self._lock:
            done = Future()
            if self._demo is not None:
                demo, self._demo = self._demo, None
                self._next = demo.index
                self._queue.put(('abort', demo, done))
                return Outcome(True, f'discarded {demo.name} in progress', done)
            demo, self._deletable = self._deletable, None
            if demo is None:
                return Outcome(False, 'no demonstration to discard (none in progress, and none '
                                      'recorded since the last discard or start-up)')
            if self.completed and self.completed[-1] == demo.name:
                self.completed.pop()
            self._next = demo.index
            self._queue.put(('delete', demo, done))
            return Outcome(True, f'discarding the last recorded demonstration {demo.name}', done)

    def apply(self, gesture):
        """Carry out a button gesture: ``'start'``, ``'stop'`` or ``'discard'``."""
        requests = {GESTURE_START: self.start, GESTURE_STOP: self.stop,
                    GESTURE_DISCARD: self.discard}
        if gesture not in requests:
            raise ConfigError(f'gesture: expected one of {sorted(requests)}, got {gesture!r}')
        return requests[gesture]()

    def record_command(self, t_ns, twist6):
        """Queue a relayed command logged at ``t_ns`` if a demonstration is in progress."""
        with self._lock:
            demo = self._demo
            if demo is None:
                return False
            self._queue.put(('command', demo, int(t_ns), twist6))
            demo.commands += 1
        return True

    def record_pose(self, t_ns, cdr):
        """Queue a pose (``PoseStamped`` as CDR bytes) logged at ``t_ns`` if recording."""
        with self._lock:
            demo = self._demo
            if demo is None:
                return False
            self._queue.put(('pose', demo, int(t_ns), cdr))
            demo.poses += 1
        return True

    def close(self, timeout_s=30.0):
        """Finish the demonstration in progress (as a complete one) and stop the writer thread.

        Returns
        -------
        Outcome or None
            The stop of the demonstration that was in progress, if one was.
        """
        with self._lock:
            if self._closed:
                return None
        outcome = self.stop() if self._demo is not None else None
        with self._lock:
            self._closed = True
            self._queue.put(('quit',))
        self._writer.join(timeout_s)
        if self._writer.is_alive():
            self._log('error', f'the bag writer did not finish within {timeout_s} s; the last '
                               f'demonstration may be incomplete in {self.partial_dir}')
        return outcome

    # -- the writer thread --------------------------------------------------------------------

    def _items(self):
        """The queue's items, in batches: between two, the thread sleeps ``BATCH_PAUSE_S``.

        A thread that waits in ``get`` is woken by every message put, a thousand times a second
        and more while the relay records, and each wake-up is a context switch that costs the
        relay's process far more than writing the message; paused, it finds a batch waiting.
        """
        while True:
            yield self._queue.get()
            while True:
                try:
                    yield self._queue.get_nowait()
                except queue.Empty:
                    break
            time.sleep(BATCH_PAUSE_S)

    def _write_loop(self):
        writers = {}  # demo name -> DemoBagWriter (or None after a failure)
        failed = {}
        for item in self._items():
            kind = item[0]
            if kind == 'quit':
                break
            demo = item[1]
            try:
                if kind == 'command':
                    writer = writers.get(demo.name)
                    if writer is not None:
                        writer.write_command(item[2], item[3])
                elif kind == 'pose':
                    writer = writers.get(demo.name)
                    if writer is not None:
                        writer.write_message(POSE_TOPIC, POSE_TYPE, item[2], item[3])
                elif kind == 'open':
                    demo.partial.parent.mkdir(parents=True, exist_ok=True)
                    writers[demo.name] = DemoBagWriter(demo.partial, self.storage,
                                                       qos=self._offered_qos())
                elif kind == 'close':
                    item[2].set_result(self._finish(demo, writers.pop(demo.name, None),
                                                    failed.pop(demo.name, None)))
                elif kind == 'abort':
                    writer = writers.pop(demo.name, None)
                    failed.pop(demo.name, None)
                    if writer is not None:
                        writer.close()
                    shutil.rmtree(demo.partial, ignore_errors=True)
                    item[2].set_result(DemoInfo(demo.name, demo.partial, discarded=True))
                    self._log('info', f'{demo.name}: discarded')
                elif kind == 'delete':
                    shutil.rmtree(demo.final)
                    _fsync_dir(self.path)
                    item[2].set_result(DemoInfo(demo.name, demo.final, discarded=True))
                    self._log('info', f'{demo.name}: discarded, {demo.final} deleted')
            except (UmanipError, OSError) as err:
                # The demonstration is lost, the session goes on: later demonstrations get
                # fresh bags, and the request that waits for this one is told why.
                self._log('error', f'{demo.name}: {kind} failed: {err}')
                if kind in ('command', 'pose', 'open'):
                    broken = writers.pop(demo.name, None)
                    failed.setdefault(demo.name, err)
                    if broken is not None:
                        _close_quietly(broken, self._log)
                elif not item[2].done():
                    item[2].set_exception(err)
        for name, writer in writers.items():
            # Only reached if close() timed out a stop; keep what was written readable.
            _close_quietly(writer, self._log)

    def _finish(self, demo, writer, error):
        if writer is not None:
            writer.close()
        if error is not None or writer is None:
            raise BagFormatError(f'{demo.final}: the demonstration is incomplete ({error}) and '
                                 f'was left out of the session; what was written is in '
                                 f'{demo.partial}')
        _fsync_tree(demo.partial)
        self.path.mkdir(parents=True, exist_ok=True)
        os.rename(demo.partial, demo.final)
        _fsync_dir(self.path)
        counts = writer.counts
        info = DemoInfo(demo.name, demo.final, counts.get(COMMAND_TOPIC, 0),
                        counts.get(POSE_TOPIC, 0))
        self._log('info', str(info))
        return info


def _close_quietly(writer, log):
    try:
        writer.close()
    except UmanipError as err:
        log('error', str(err))


def _fsync_tree(folder):
    """Flush a finished bag to disk before it is published, so a power cut cannot undo it."""
    for entry in Path(folder).iterdir():
        fd = os.open(entry, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    _fsync_dir(folder)


def _fsync_dir(folder):
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
