"""``curator`` over real DDS: ``~/resolve_conflicts`` end to end on bags, busy, bad input."""

import gc
import hashlib
import json
import shutil
import threading
import weakref

import pytest
import yaml
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

from umanip_ros.core import paths
from umanip_ros.core.curation import plots
from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.data import bag_reader, bag_writer
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.evaluation.experiment import write_demonstration_bags
from umanip_ros.core.policy import load_policy
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop.teacher import generate_demonstrations
from umanip_ros.nodes.curator import Curator
from umanip_ros.nodes.progress import PROGRESS_QOS

SMALL = {'uncertainty_steps': 200, 'policy_steps': 200}


@pytest.fixture(scope='module')
def data_root(tmp_path_factory):
    root = tmp_path_factory.mktemp('data')
    scenario = load_scenario('one_obstacle')
    write_demonstration_bags(generate_demonstrations(scenario, n=6, seed=3), scenario,
                             root / 'session_1')
    broken = root / 'broken' / 'demo_000'
    broken.mkdir(parents=True)
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    (broken / 'demo_000.mcap').write_bytes(b'\x89MCAP0\r\n' + b'\0' * 16)
    # A bag folder inside the root whose storage file is a link to one outside it.
    outside = tmp_path_factory.mktemp('outside')
    write_demonstration_bags(generate_demonstrations(scenario, n=1, seed=4), scenario, outside)
    real = next(outside.rglob('metadata.yaml')).parent
    linked = root / 'linked' / real.name
    linked.mkdir(parents=True)
    shutil.copy(real / 'metadata.yaml', linked / 'metadata.yaml')
    for file in real.glob('*.mcap'):
        (linked / file.name).symlink_to(file)
    (root / 'out_link').symlink_to(outside)
    return root


def _hashes(folder):
    return {p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob('*')) if p.is_file()}


@pytest.fixture
def curator(ros_graph, data_root):
    graph = ros_graph()
    params = {'data_root': str(data_root), 'bag_path': 'session_1', **SMALL}
    node = graph.add(Curator(context=graph.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()]))
    probe = graph.probe('probe')
    client = probe.create_client(Trigger, '/curator/resolve_conflicts')
    graph.wait_for(client.service_is_ready, 10.0, 'the curator service')

    def call_async():
        return client.call_async(Trigger.Request())

    def call(timeout=120.0):
        future = call_async()
        graph.wait_for(future.done, timeout, 'the curator to answer')
        return future.result()

    return graph, node, call, call_async


def test_yaml_matches_declared_defaults(ros_graph, declared_defaults):
    graph = ros_graph()
    node = graph.add(Curator(context=graph.context))
    text = (paths.config_dir() / 'curator.yaml').read_text()
    assert yaml.safe_load(text) == {'curator': {'ros__parameters': declared_defaults(node)}}
    assert {k: declared_defaults(node)[k] for k in CurationParams().to_dict()} == \
        CurationParams().to_dict()


def test_bad_configuration_stops_the_node_at_start(ros_graph, tmp_path):
    graph = ros_graph()
    with pytest.raises(ConfigError, match='data_root'):
        Curator(context=graph.context, parameter_overrides=[
            Parameter('data_root', value=str(tmp_path / 'missing'))])
    with pytest.raises(ConfigError, match='tau'):
        Curator(context=graph.context, parameter_overrides=[Parameter('tau', value=-1.0)])


def test_resolve_conflicts_end_to_end_and_busy_meanwhile(curator, data_root):
    graph, node, call, call_async = curator
    progress, lock = [], threading.Lock()
    watcher = graph.probe('watcher')

    def on_progress(msg):
        with lock:
            progress.append(json.loads(msg.data))
    watcher.create_subscription(String, '/curator/progress', on_progress, PROGRESS_QOS)
    graph.wait_for(lambda: watcher.count_publishers('/curator/progress') > 0, 10.0,
                   'the progress topic')
    before = _hashes(data_root / 'session_1')
    first = call_async()
    graph.wait_for(lambda: node.curating is not None, 10.0, 'the job to start')
    busy = call(timeout=10.0)                      # answered at once while the job runs
    assert not busy.success and busy.message.startswith('busy')
    assert not first.done()
    graph.wait_for(first.done, 120.0, 'the curation to finish')
    reply = first.result()
    assert reply.success, reply.message
    result = json.loads(reply.message)
    out = data_root / 'curated'
    assert result['output_dir'].startswith(str(out / 'session_1_'))
    assert result['demonstrations'] == 6
    assert result['kept'] + result['removed'] == result['samples']
    assert result['conflict_clusters'] == sum(c['conflict'] for c in result['clusters'])
    assert sum(d['removed'] for d in result['removed_per_demonstration']) == result['removed']
    assert {'read_s', 'resolve_s', 'train_policy_s', 'total_s'} <= set(result['durations'])
    report = json.loads((data_root / result['outputs']['report']).read_text())
    assert report['counts']['removed'] == result['removed']
    assert report['parameters']['uncertainty_steps'] == SMALL['uncertainty_steps']
    assert load_policy(result['policy']).predict([0.7, 0.0]).shape == (2,)
    assert len(result['outputs']['bags']) == 6
    assert _hashes(data_root / 'session_1') == before     # the input is only read
    # ~/progress told the phase, step and ETA while the blocking call ran.
    graph.wait_for(lambda: progress and progress[-1]['phase'] == 'done', 10.0, 'done')
    with lock:
        seen = list(progress)
    assert seen[0]['phase'] == 'started' and seen[0]['job'] == str(data_root / 'session_1')
    training = [m for m in seen if m['steps']]
    assert {m['phase'] for m in training} >= {'policy (curated)', 'policy (raw)'}
    assert all(m['eta_s'] >= 0 and 0 < m['step'] <= m['steps'] for m in training)
    assert any('conflict(s) resolved' in m['message'] for m in seen)
    assert [m['elapsed_s'] for m in seen] == sorted(m['elapsed_s'] for m in seen)
    # A second run goes to a new folder.
    again = json.loads(call().message)['output_dir']
    assert again != result['output_dir']


@pytest.mark.parametrize('name, value, reason', [
    ('bag_path', 'nope', 'does not exist'),
    ('bag_path', '/etc', 'outside data_root'),
    ('bag_path', 'escape', 'outside data_root'),        # a symlink out of the root
    ('bag_path', 'linked', 'outside data_root'),        # a bag whose .mcap links out
    ('output_dir', 'out_link', 'outside data_root'),    # an output folder that links out
    ('bag_path', 'broken', 'expected a storage name'),  # a damaged bag
    ('bag_path', '', 'empty'),
    ('output_dir', '/tmp', 'outside data_root'),
    ('tau', -1.0, 'tau'),
    ('variant', 'best', 'variant'),
])
def test_bad_input_fails_with_the_reason_and_the_node_stays_up(curator, data_root, name, value,
                                                               reason):
    graph, node, call, _ = curator
    escape = data_root / 'escape'
    if not escape.is_symlink():
        escape.symlink_to('/usr')
    assert node.set_parameters([Parameter(name, value=value)])[0].successful
    reply = call(timeout=60.0)
    assert not reply.success and reason in reply.message, reply.message
    # Still answering, and nothing was written for the refused call.
    assert node.curating is None
    assert not call(timeout=60.0).success
    assert not any((data_root / 'curated').glob('nope*'))


def test_a_job_keeps_no_figure_once_answered(ros_graph, data_root):
    # What a long-running curator kept per call: closed matplotlib figures, reference cycles
    # that hold their pixel buffers.  A figure that lived through a job is in the collector's
    # oldest generation, which Python collects only now and then.
    figures = []

    def curate(paths, out, params, progress=None, log=None, root=None, source=None):
        plt = plots.pyplot()
        fig, ax = plt.subplots()
        ax.plot([0.0, 1.0], [0.0, 1.0])
        out.mkdir(parents=True)
        fig.savefig(out / 'figure.png')
        plt.close(fig)
        figures.append(weakref.ref(fig))
        gc.collect()    # as after a job's many allocations: the figure is old now
        return {'counts': {'samples': 1, 'demonstrations': 1, 'removed': 0, 'kept': 1,
                           'conflict_clusters': 0, 'resolved': 0},
                'unresolved': [], 'tau': 0.0, 'clusters': [], 'removed_per_demonstration': [],
                'outputs': {'policy': str(out / 'policy')}, 'durations': {}}

    graph = ros_graph()
    graph.add(Curator(curate=curate, context=graph.context, parameter_overrides=[
        Parameter('data_root', value=str(data_root)), Parameter('bag_path', value='session_1')]))
    client = graph.probe('probe').create_client(Trigger, '/curator/resolve_conflicts')
    for _ in range(3):
        response = graph.call(client, Trigger.Request(), 'curator', timeout=30.0)
        assert response.success, response.message
        assert figures[-1]() is None, 'the job\'s figure is still in memory'


def test_the_topics_are_parameters(curator, data_root):
    """A recording whose topics have other names is curated once the parameters name them."""
    graph, node, call, _ = curator
    renamed = data_root / 'renamed'
    for bag in bag_reader.find_bags([data_root / 'session_1']):
        streams = bag_reader.read_bag(bag)
        poses = zip(streams.pose_stamps_ns.tolist(), streams.poses.tolist())
        commands = zip(streams.command_stamps_ns.tolist(), streams.commands.tolist())
        events = sorted([(t, 0, v) for t, v in poses] + [(t, 1, v) for t, v in commands])
        with bag_writer.DemoBagWriter(renamed / bag.name, command_topic='/teacher/twist',
                                      pose_topic='/arm/pose') as writer:
            for t, is_command, v in events:
                (writer.write_command if is_command else writer.write_pose)(t, v)
    assert node.set_parameters([Parameter('bag_path', value='renamed')])[0].successful
    reply = call()
    assert not reply.success and '/lbr/command/twist' in reply.message, reply.message
    assert all(r.successful for r in node.set_parameters([
        Parameter('command_topic', value='/teacher/twist'),
        Parameter('pose_topic', value='/arm/pose')]))
    reply = call()
    assert reply.success, reply.message
    report = json.loads(next((data_root / 'curated').glob('renamed_*/report.json')).read_text())
    assert report['source']['command_topic'] == '/teacher/twist'
    assert report['source']['pose_topic'] == '/arm/pose'
    assert report['counts']['demonstrations'] == 6
