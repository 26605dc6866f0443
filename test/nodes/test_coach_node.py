"""``coach`` over real DDS: ``~/status`` and ``~/markers`` after each bag of a session folder.

A conflicting demonstration brings a conflict with its choices and who loses a branch, a
consistent session says "no conflict", a tie is called a tie, a corrupt bag is skipped with a
message naming it; the bags are only read.
"""

import hashlib
import json
import threading

import pytest
import yaml
from rclpy.parameter import Parameter
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from umanip_ros.core import paths
from umanip_ros.core.data.schema import POSE_FRAME
from umanip_ros.core.errors import ConfigError
from umanip_ros.nodes.coach import Coach
from umanip_ros.nodes.qos import LATCHED

#: Few training steps and no pictures keep the fits short; confirm stays on (the default).
FAST = {'uncertainty_steps': 200, 'pictures': False, 'poll_period': 0.05}


class Listener:
    """The coach's ``~/status`` (parsed) and ``~/markers``, as they arrive."""

    def __init__(self, graph):
        self.graph = graph
        self.status, self.markers, self.lock = [], [], threading.Lock()
        probe = graph.probe('listener')
        probe.create_subscription(String, '/coach/status', self._on_status, LATCHED)
        probe.create_subscription(MarkerArray, '/coach/markers', self._on_markers, LATCHED)

    def _on_status(self, msg):
        with self.lock:
            self.status.append(json.loads(msg.data))

    def _on_markers(self, msg):
        with self.lock:
            self.markers.append(msg)

    def wait(self, demonstrations, fit='from scratch', timeout=120.0):
        """The first status of ``demonstrations`` demonstrations from a fit ``fit``."""
        def found():
            with self.lock:
                return next((s for s in self.status if s['demonstrations'] == demonstrations
                             and s['fit'] == fit), None)
        return self.graph.wait_for(found, timeout, f'a status of {demonstrations} '
                                   f'demonstrations ({fit})')


@pytest.fixture
def coach(ros_graph, tmp_path):
    """``coach(**params)``: a coach node on ``tmp_path/session`` and a Listener."""
    def make(**params):
        graph = ros_graph()
        listener = Listener(graph)
        overrides = {'session_dir': str(tmp_path / 'session'), **FAST, **params}
        graph.add(Coach(context=graph.context, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()]))
        return tmp_path / 'session', listener
    return make


def _hashes(folder):
    return {p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob('*')) if p.is_file()}


def test_yaml_matches_declared_defaults(ros_graph, declared_defaults, tmp_path):
    graph = ros_graph()
    node = graph.add(Coach(context=graph.context, parameter_overrides=[
        Parameter('session_dir', value=str(tmp_path))]))
    declared = declared_defaults(node)
    text = yaml.safe_load((paths.config_dir() / 'coach.yaml').read_text())
    assert text == {'coach': {'ros__parameters': dict(declared, session_dir='')}}
    # The curation parameters are the curator's, so that the decisions are the same.
    curator = yaml.safe_load((paths.config_dir() / 'curator.yaml').read_text())
    shared = set(declared) & set(curator['curator']['ros__parameters'])
    assert {'tau', 'm', 'variant', 'uncertainty_steps', 'state_names'} <= shared
    assert all(declared[k] == curator['curator']['ros__parameters'][k] for k in shared)


def test_an_empty_session_dir_or_bad_parameter_stops_the_node(ros_graph, tmp_path):
    graph = ros_graph()
    with pytest.raises(ConfigError, match='session_dir'):
        Coach(context=graph.context)
    with pytest.raises(ConfigError, match='min_cover'):
        Coach(context=graph.context, parameter_overrides=[
            Parameter('session_dir', value=str(tmp_path)), Parameter('min_cover', value=-2)])


def test_a_consistent_session_says_no_conflict_then_a_conflicting_demo_brings_hints(
        coach, toy_bags):
    session, listener = coach()
    waiting = listener.wait(0, fit='')
    assert 'waiting for demonstrations' in waiting['summary']
    toy_bags(session, [1, 1, 1])
    consistent = listener.wait(3)
    assert consistent['no_conflict'] and consistent['conflicts'] == []
    assert 'no conflict' in consistent['summary']
    toy_bags(session, [-1, -1], first=3)            # two demonstrations the other way
    before = _hashes(session)
    warm = listener.wait(5, fit='warm start')
    status = listener.wait(5)
    assert status['update'] > warm['update'] and status['confirmed']
    [c] = status['conflicts']
    assert not status['no_conflict'] and c['verdict'] == 'weak majority'
    assert sorted(ch['votes'] for ch in c['choices']) == [2, 3]
    kept = next(ch for ch in c['choices'] if ch['kept'])
    assert kept['demonstrations'] == ['demo_000', 'demo_001', 'demo_002']
    assert c['loses_branch'] == ['demo_003', 'demo_004'] == status['would_lose_a_branch']
    assert set(c['where']) == {'x', 'y'} and 'would tie it' in c['advice']
    assert all(h['text'].startswith('demonstrate ') for h in status['coverage'])
    # The markers of that update: the conflict's samples, an arrow per choice, in the pose frame.
    markers = listener.graph.wait_for(
        lambda: next((m for m in reversed(listener.markers)
                      if any(k.ns == 'choices' for k in m.markers)), None), 10.0, 'markers')
    assert markers.markers[0].action == Marker.DELETEALL
    arrows = [m for m in markers.markers if m.ns == 'choices']
    assert len(arrows) == 2 and all(m.type == Marker.ARROW and len(m.points) == 2
                                    for m in arrows)
    assert {m.header.frame_id for m in markers.markers} == {POSE_FRAME}
    assert _hashes(session) == before               # the coach only read them


def test_a_tie_is_called_a_tie(coach, toy_bags):
    session, listener = coach()
    toy_bags(session, [1, -1, 1, -1, 1, -1])
    status = listener.wait(6)
    [c] = status['conflicts']
    assert c['tie'] and c['verdict'] == 'tie'
    assert sorted(ch['votes'] for ch in c['choices']) == [3, 3]
    assert '3 against 3: a tie, one more demonstration decides' in status['summary']


def test_a_corrupt_bag_is_skipped_with_a_message(coach, toy_bags):
    session, listener = coach(confirm=False)
    toy_bags(session, [1, 1, 1])
    broken = session / 'demo_003'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    (broken / 'demo_003.mcap').write_bytes(b'\x89MCAP0\r\n' + b'\0' * 16)
    status = listener.graph.wait_for(
        lambda: next((s for s in list(listener.status) if s['skipped']), None), 60.0,
        'a status naming the corrupt bag')
    [skipped] = status['skipped']
    assert skipped['bag'].endswith('demo_003') and 'demo_003' in skipped['error']
    assert '1 unreadable bag(s) skipped' in status['summary']
    assert status['demonstrations'] == 3 and status['no_conflict']
