"""The coach's loop over a session folder: warm updates, the confirming fit from scratch, its
giving way to a new demonstration, the picture, the worker thread; and its last report against
the curator's decision on the shipped scenarios."""

import os
import shutil
import threading
import time

import pytest

from umanip_ros.core import paths
from umanip_ros.core.curation.coach import Coach, CoachLoop, CoachParams, SCRATCH, WARM
from umanip_ros.core.curation.feedback import disagreements
from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.curation.pipeline import curate
from umanip_ros.core.evaluation.experiment import write_demonstration_bags
from umanip_ros.core.task.scenario import load_scenario
from umanip_ros.core.teleop.teacher import generate_demonstrations

FAST = CurationParams(uncertainty_steps=200)


def _loop(session, params=FAST, **coach):
    published, lines = [], []
    loop = CoachLoop(session, Coach(params, CoachParams(**coach)), published.append,
                     lambda level, line: lines.append((level, line)))
    return loop, published, lines


def _settle(loop):
    """Step until the loop has nothing left to do (each bag needs two polls to count)."""
    for _ in range(50):
        if not loop.step() and not loop.step():
            return
    raise AssertionError('the coach never came to rest')


def test_each_change_gets_a_warm_update_then_a_confirmation_from_scratch(tmp_path, toy_bags):
    session = tmp_path / 's'
    loop, published, lines = _loop(session)
    loop.step()
    assert published[-1].demonstrations == 0 and 'waiting for demonstrations' in lines[-1][1]
    toy_bags(session, [1, 1, 1])
    _settle(loop)
    # The first fit is from scratch already: nothing to confirm.
    assert [f.fit for f in published[1:]] == [SCRATCH]
    assert published[-1].demonstrations == 3 and published[-1].conflicts == []
    toy_bags(session, [-1, -1], first=3)
    _settle(loop)
    warm, confirmed = published[-2:]
    assert (warm.fit, confirmed.fit) == (WARM, SCRATCH) and confirmed.confirmed
    assert confirmed.demonstrations == 5 and confirmed.update > warm.update
    [c] = confirmed.conflicts
    assert c.loses_branch == ['demo_003', 'demo_004'] and c.verdict == 'weak majority'
    # The picture of the last update, named in its status, drawn once the coach was idle.
    picture = session / 'coach' / 'demonstrations_005.png'
    assert confirmed.picture == str(picture) and picture.stat().st_size > 10_000
    assert ('info', f'picture: {picture}') in lines
    assert any(line.startswith('conflict at x ') for _, line in lines)


def test_the_fit_from_scratch_gives_way_to_a_new_demonstration(tmp_path, toy_bags):
    session = tmp_path / 's'
    toy_bags(session, [1, 1])
    loop, published, lines = _loop(session, pictures=False)
    _settle(loop)
    toy_bags(session, [1], first=2)
    loop.step()
    loop.step()                                 # the warm update of demo_002
    assert published[-1].fit == WARM and published[-1].demonstrations == 3
    # demo_003 arrives just after the loop looked (its poll saw nothing new) and started
    # the confirmation: the fit stops at its first progress report and publishes nothing,
    # and demo_003 gets its warm update next.
    loop.watcher.poll = lambda: type(loop._state)()
    toy_bags(session, [1], first=3)
    n = len(published)
    assert loop.step() and len(published) == n
    assert ('info', 'the fit from scratch gave way to a new demonstration') in lines
    del loop.watcher.poll
    _settle(loop)
    assert [f.demonstrations for f in published[n:]] == [4, 4]
    assert [f.fit for f in published[n:]] == [WARM, SCRATCH]
    # Stopping the coach stops a confirmation too, silently: nothing is lost, nothing said.
    toy_bags(session, [1], first=4)
    loop.step()
    loop.step()
    n, said = len(published), len(lines)
    loop.stop()
    assert loop.step() and len(published) == n and len(lines) == said


def test_an_unreadable_bag_is_named_in_the_status_once_and_the_rest_counts(tmp_path, toy_bags):
    session = tmp_path / 's'
    toy_bags(session, [1, 1, 1])
    loop, published, lines = _loop(session, confirm=False, pictures=False)
    _settle(loop)
    broken = session / 'demo_003'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('not: [a bag')
    _settle(loop)
    assert published[-1].demonstrations == 3
    [(bag, error)] = published[-1].skipped.items()
    assert bag.name == 'demo_003' and 'metadata.yaml' in error
    warnings = [line for level, line in lines if level == 'warn']
    assert len(warnings) == 1 and 'demo_003' in warnings[0] and 'skipped' in warnings[0]
    assert published[-1].to_dict()['skipped'][0]['bag'].endswith('demo_003')
    assert '1 unreadable bag(s) skipped' in published[-1].summary()


def test_a_discarded_demonstration_no_longer_counts(tmp_path, toy_bags):
    session = tmp_path / 's'
    toy_bags(session, [1, 1, 1, -1, -1])
    loop, published, _ = _loop(session, confirm=False, pictures=False)
    _settle(loop)
    assert published[-1].conflicts
    shutil.rmtree(session / 'demo_004')
    shutil.rmtree(session / 'demo_003')
    _settle(loop)
    assert published[-1].demonstrations == 3 and published[-1].conflicts == []


def test_the_worker_runs_at_lowered_priority_and_survives_a_failing_update(tmp_path, toy_bags):
    session = tmp_path / 's'
    toy_bags(session, [1, 1])
    seen = []

    class Failing(Coach):
        def update(self, *args, **kwargs):
            seen.append(os.getpriority(os.PRIO_PROCESS, threading.get_native_id()))
            if len(seen) == 2:
                raise RuntimeError('a bug')
            return super().update(*args, **kwargs)
    published, lines = [], []
    loop = CoachLoop(session, Failing(FAST, CoachParams(poll_period=0.02, niceness=7,
                                                        pictures=False)),
                     published.append, lambda level, line: lines.append((level, line)))
    mine = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    loop.start()
    try:
        deadline = time.monotonic() + 60
        while len(published) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
            if len(seen) == 2:
                toy_bags(session, [1], first=2)   # after the failure, a new bag: updated
                seen.append(None)
    finally:
        loop.stop()
    assert seen[0] == mine + 7                 # the worker thread only; this one is as it was
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == mine
    assert any(level == 'error' and 'RuntimeError: a bug' in line for level, line in lines)
    assert published[-1].demonstrations == 3


SHIPPED = sorted(p.stem for p in paths.scenario_dir().glob('*.yaml'))


@pytest.mark.slow
@pytest.mark.parametrize('name', SHIPPED)
def test_the_last_report_agrees_with_the_curator_on_the_shipped_scenarios(tmp_path, name):
    sc = load_scenario(name)
    fields = ['x', 'y', 'z'][:sc.dims]
    params = CurationParams(state_names=fields, action_names=[f'v{f}' for f in fields],
                            policy_steps=10)
    stage, session = tmp_path / 'stage', tmp_path / 'session'
    bags = write_demonstration_bags(generate_demonstrations(sc), sc, stage)
    session.mkdir()
    loop, published, _ = _loop(session, params, pictures=False)
    os.rename(bags[0], session / bags[0].name)
    _settle(loop)
    for bag in bags[1:]:                        # the rest at once: one warm update of all
        os.rename(bag, session / bag.name)
    _settle(loop)
    last = published[-1]
    assert last.demonstrations == len(bags) and last.fit == SCRATCH
    report = curate([session], tmp_path / 'curated', params, train_raw=False)
    status = last.to_dict()
    assert disagreements(status['conflicts'], report['clusters']) == []
    assert status['would_lose_a_branch'] == [f'demo_{int(e):03d}' for e in
                                             report['rejected_demonstrations']]
