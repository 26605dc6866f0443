"""The demo's two phases for one scenario: record and curate, then evaluate every policy.

:func:`record_and_curate` lets the scripted teacher demonstrate through the relay's buttons until
the session holds the demonstrations, with the ``coach`` beside the relay (its feedback after
each demonstration goes into the log), calls ``/curator/resolve_conflicts`` on it, takes the
coach's last report on the same bags and starts the mixture-density baseline's training in
the background;
:func:`evaluate_policies` drives the simulated arm with the ``policy`` node from the
evaluator's start points, one model after the other in one graph, each trial decided by
:class:`umanip_ros.core.evaluation.trials.Trial`.
"""

import json
import time
from pathlib import Path

import numpy as np

from umanip_ros.core.curation.coach import DETECTION
from umanip_ros.core.curation.feedback import coach_entry
from umanip_ros.core.data import bag_reader
from umanip_ros.core.data.schema import POSE_TOPIC, SPACENAV_JOY_TOPIC
from umanip_ros.core.errors import UmanipError
from umanip_ros.core.evaluation.pointmass import evaluation_starts
from umanip_ros.core.evaluation.results import train_mdn
from umanip_ros.core.evaluation.trials import summarize, Trial
from umanip_ros.core.forked import ForkedCall
from umanip_ros.demo.graph import CALL_TIMEOUT_S, Graph, START_TIMEOUT_S

SETTLE_TOLERANCE_M = 0.005
#: Wall time the demo waits, after the curation, for the coach's confirmed report of every bag.
#: The coach runs at lowered priority beside the recording and the training, so it may lag; the
#: demo then takes its latest report and says so.
COACH_WAIT_S = 60.0
#: The MDN's training gives way to the trials (os.nice).
MDN_NICE = 10


def _wait(predicate, timeout_s, what, graph, poll_s=0.05):
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        graph.check_alive()
        if time.monotonic() > deadline:
            raise UmanipError(f'{what}: nothing after {timeout_s:g} s of wall time')
        time.sleep(poll_s)


def record_and_curate(scenario, out, n_demos, params, opts, log):
    """Phase 1: record the demonstrations through the relay with the coach beside it, curate
    them, take the coach's last report, start the MDN's training (:func:`start_mdn`).

    Returns ``(summary, models, n_bags, coach, mdn)``: ``mdn`` is the training's
    :class:`~umanip_ros.core.forked.ForkedCall` (``models['mdn']`` exists once it is done).
    """
    tag = f'[{scenario.name}]'
    source = str(Path(scenario.source).resolve())
    graph = Graph(opts.processes, out / 'logs' / 'record')
    try:
        w = graph.watch
        graph.start('curator', data_root=str(out), bag_path='demos', output_dir='curated',
                    **_curator_params(params))
        session = out / 'demos'
        graph.start('coach', **_coach_params(params, session, source))
        graph.start('iiwa_sim', scenario=source, publish_clock=True,
                    real_time_factor=float(opts.record_rtf))
        graph.start('ee_pose')
        # The relay holds the scenario's plane and the tool pointing down, in the frame the
        # simulated driver reads (its default, as the current driver's).
        graph.start('teleop_relay', output_dir=str(out), session='demos',
                    plane_z=float(scenario.height))
        # Started beside the others: the teacher presses nothing before the demo asks it to,
        # and the demo asks once the relay is up and its buttons have matched the relay.
        graph.start('scripted_teacher', scenario=source, demonstrations=int(n_demos))
        if not w.client('trigger', '/teleop_relay/start_demo').wait_for_service(
                timeout_sec=START_TIMEOUT_S):
            graph.check_alive()
            raise UmanipError('teleop_relay did not come up')
        _wait(lambda: w.count_publishers(SPACENAV_JOY_TOPIC) and
              w.count_subscribers(SPACENAV_JOY_TOPIC) and
              w.client('trigger', '/scripted_teacher/start_demo').service_is_ready(),
              START_TIMEOUT_S, f'{tag} scripted_teacher', graph)
        # The teacher presses start only once its twist and buttons have matched a subscriber
        # (the relay's), however long discovery takes.
        _record(w, graph, session, int(n_demos), tag, log)
        # Free the CPU for the training: the simulator would go on stepping and publishing.
        if opts.processes:
            graph.stop('scripted_teacher', 'teleop_relay', 'ee_pose', 'iiwa_sim')
        else:
            # Nodes in this process go only with their graph (see Graph.stop): a new graph
            # with a new curator.
            graph.close()
            graph = Graph(False, out / 'logs' / 'curate')
            w = graph.watch
            graph.start('curator', data_root=str(out), bag_path='demos', output_dir='curated',
                        **_curator_params(params))
            graph.start('coach', **_coach_params(params, session, source))
        bags = bag_reader.find_bags([session])
        log(f'{tag} recorded {len(bags)} demonstration bag(s) in {session}')

        log(f'{tag} calling /curator/resolve_conflicts on {session}')
        t = time.monotonic()
        result = w.trigger('/curator/resolve_conflicts', timeout_s=1800.0)
        if not result.success:
            raise UmanipError(f'{tag} /curator/resolve_conflicts failed: {result.message}')
        summary = json.loads(result.message)
        log(f'{tag} {summary["conflict_clusters"]} conflict cluster(s), removed '
            f'{summary["removed"]} of {summary["samples"]} samples '
            f'({time.monotonic() - t:.0f} s)')
        coach = coach_entry(_coach_report(w, graph, len(bags), tag, log), summary['clusters'])
        log(f'{tag} coach ' + ('agrees with the curator' if coach['agrees_with_curator'] else
                               'differs from the curator: ' + '; '.join(coach['disagreements'])))
    finally:
        graph.close()

    mdn = start_mdn(session, params, out, tag, log)
    models = {'raw': summary['outputs']['policy_raw'], 'curated': summary['outputs']['policy'],
              'mdn': str(out / 'policy_mdn')}
    return summary, models, len(bags), coach, mdn


def start_mdn(session, params, out, tag, log):
    """Train the mixture-density policy on the raw data in a child process of lower priority,
    while the trials of the other policies run: they leave a part of a core unused, and the
    training has it.  Returns the :class:`~umanip_ros.core.forked.ForkedCall`; its result is
    the training's time (s).  A fresh interpreter (``spawn``): this process has threads."""
    log(f'{tag} training the mixture-density policy on the raw data, in the background (nice '
        f'{MDN_NICE}) while the other policies are evaluated')
    return ForkedCall(_train_mdn, session, params, out, name='training the MDN', spawn=True,
                      nice=MDN_NICE)


def _train_mdn(_inbox, session, params, out):
    t = time.monotonic()
    train_mdn(session, params, out)
    return time.monotonic() - t


def _coach_report(w, graph, n_bags, tag, log):
    """The coach's confirmed report of all ``n_bags`` bags (its latest one after
    :data:`COACH_WAIT_S`, said so), logged.  Counted in bags: a bag may hold several
    demonstrations (``bag_reader.read_dataset`` splits at gaps), for the coach as for the
    curator."""
    def confirmed():
        with w.lock:
            st = dict(w.coach)
        return st if len(st.get('bags', [])) == n_bags and st.get('confirmed') else None
    try:
        status = _wait(confirmed, COACH_WAIT_S, f'{tag} the coach', graph)
    except UmanipError as err:
        with w.lock:
            status = dict(w.coach)
        log(f'{tag} coach: no confirmed report of {n_bags} bags ({err}); its latest: '
            f'{len(status.get("bags", []))} bag(s), {status.get("fit") or "no fit"}')
    log(f'{tag} coach: {status.get("summary", "no report")}')
    for hint in status.get('coverage', []):
        log(f'{tag} coach: {hint["text"]}')
    return status


def evaluate_policies(scenario, out, models, n_trials, opts, log, pending=None):
    """Phase 2: drive the arm with the policy node from each start, one model after the other.

    One graph for all the models: the policy node, disabled between them, takes the next one
    through its ``model_path`` parameter, so the simulator and the nodes start once.
    ``pending`` maps a model still being trained to its :class:`ForkedCall`, waited for before
    its trials (the first model must be there).
    """
    pending = pending or {}
    tag = f'[{scenario.name}]'
    source = str(Path(scenario.source).resolve())
    starts = evaluation_starts(scenario, n_trials)
    evaluations, rtf = {}, {}
    graph = Graph(opts.processes, out / 'logs' / 'evaluate')
    try:
        w = graph.watch
        graph.start('iiwa_sim', scenario=source, publish_clock=True,
                    real_time_factor=float(opts.eval_rtf))
        graph.start('ee_pose')
        # No relay in this graph: the policy drives alone (relay_node '').
        first = next(iter(models))   # the model the policy node starts with
        graph.start('policy', model_path=models[first], enabled=False,
                    relay_node='', plane_z=float(scenario.height))
        _wait(lambda: w.client('set_bool', '/policy/enable').service_is_ready(),
              START_TIMEOUT_S, f'{tag} /policy/enable', graph)
        # The poses must reach this node before the first reset: the unpaced simulator runs on
        # meanwhile, and an arm at rest drifts (about 5 mm a minute of sim time), so a reset
        # made before discovery had finished could be minutes of sim time old, and out of the
        # settle tolerance, when the first pose arrived.
        _wait(lambda: w.now_s() >= 0, START_TIMEOUT_S, f'{tag} a pose on {POSE_TOPIC}', graph)
        for name, model in models.items():
            if name in pending:
                t = time.monotonic()
                trained = pending[name].result()
                log(f'{tag} {name} trained in the background in {trained:.0f} s (waited '
                    f'{time.monotonic() - t:.0f} s for it)')
            if name != first:
                # Disabled after every trial: the node takes the next model now.
                w.set_parameters('policy', model_path=model)
            trials = []
            wall0, sim0 = time.monotonic(), w.now_s()
            for k, start in enumerate(starts):
                trial = _run_trial(w, graph, scenario, start, tag)
                trials.append(trial)
                extra = f' ({trial.contact})' if trial.contact else ''
                log(f'{tag} {name:8s} trial {k + 1:2d}/{len(starts)}: {trial.outcome:9s} '
                    f'after {trial.duration_s:5.1f} s{extra}')
            rtf[name] = (w.now_s() - sim0) / max(time.monotonic() - wall0, 1e-9)
            evaluations[name] = r = summarize(scenario, trials)
            log(f'{tag} {name}: {r.successes}/{r.trials} successes, {r.collisions} collisions, '
                f'{r.timeouts} timeouts (sim time / wall time {rtf[name]:.1f})')
    finally:
        graph.close()
    return evaluations, rtf


def _run_trial(w, graph, scenario, start, tag):
    w.enable('policy', False)
    w.set_parameters('iiwa_sim', start_xy=[float(start[0]), float(start[1])])
    result = w.trigger('/iiwa_sim/reset')
    if not result.success:
        raise UmanipError(f'{tag} /iiwa_sim/reset: {result.message}')
    reset_s = w.now_s()

    def settled():
        with w.lock:
            return w.xy is not None and w.pose_s > reset_s and \
                np.linalg.norm(w.xy - start) <= SETTLE_TOLERANCE_M

    try:
        _wait(settled, CALL_TIMEOUT_S, f'{tag} the arm at the start {np.round(start, 4)}', graph,
              poll_s=0.005)
    except UmanipError as err:
        with w.lock:
            seen = (f'no pose on {POSE_TOPIC} has come' if w.xy is None else
                    f'the latest pose: {np.round(w.xy, 4)} at sim time {w.pose_s:.2f} s, the '
                    f'reset at {reset_s:.2f} s')
        raise UmanipError(f'{err}; {seen}') from None
    with w.lock:
        trial = Trial(scenario, start, w.pose_s)
        w.trial = trial
        w.trial_done.clear()
    w.enable('policy', True)
    # Bounded in wall time only against a stopped clock; the trial's own timeout is sim time.
    deadline = time.monotonic() + 600.0
    while not w.trial_done.wait(0.1):
        graph.check_alive()
        with w.lock:
            if trial.tick(w.pose_s) is not None:
                break
        if time.monotonic() > deadline:
            raise UmanipError(f'{tag} a trial has not ended after 600 s of wall time; is '
                              '/clock running?')
    w.enable('policy', False)
    with w.lock:
        w.trial = None
    return trial


def _bags(session):
    return sorted(p.name for p in session.glob('demo_*') if (p / 'metadata.yaml').is_file())


def _record(w, graph, session, n_demos, tag, log):
    """Have the teacher demonstrate until the relay has recorded ``n_demos`` bags."""
    t0, attempts, said = time.monotonic(), 0, 0
    while len(_bags(session)) < n_demos:
        attempts += 1
        if attempts > 2 * n_demos:
            raise UmanipError(f'{tag} only {len(_bags(session))} of {n_demos} demonstrations '
                              f'recorded after {attempts - 1} attempts; see the logs')
        before = _bags(session)
        with w.lock:
            finished = w.status.get('completed', 0) + w.status.get('failed', 0)
        result = w.trigger('/scripted_teacher/start_demo')
        if not result.success:
            raise UmanipError(f'{tag} /scripted_teacher/start_demo: {result.message}')

        def finished_now():
            with w.lock:
                st = dict(w.status)
            done = st.get('completed', 0) + st.get('failed', 0) > finished
            return st if done and st.get('state') in ('done', 'failed') else None

        status = _wait(finished_now, 120.0, f'{tag} demonstration {len(before) + 1}', graph)
        # The relay writes the bag when the stop press arrives, a moment after the teacher.
        try:
            _wait(lambda: len(_bags(session)) > len(before), 10.0, 'bag', graph)
        except UmanipError:
            pass
        new = sorted(set(_bags(session)) - set(before))
        if status['state'] != 'done' or not new:
            log(f'{tag} demonstration {status["index"]} ({status["route"]}, {status["state"]}) '
                'was not recorded; the teacher demonstrates again')
            continue
        log(f'{tag} demonstration {len(before) + 1}/{n_demos}: route {status["route"]}, '
            f'{new[0]} (sim time {w.now_s():.1f} s, wall {time.monotonic() - t0:.0f} s)')
        with w.lock:
            coach = dict(w.coach)
        if coach.get('update', 0) > said:
            # The coach's latest, which may be a demonstration behind: it never holds up the
            # recording.
            said = coach['update']
            log(f'{tag} coach ({coach["fit"] or "no fit"}): {coach["summary"]}')


def _coach_params(params, session, source):
    detection = {k: v for k, v in _curator_params(params).items() if k in DETECTION}
    return {'session_dir': str(session), 'scenario': source, **detection}


def _curator_params(params):
    return {k: (list(v) if isinstance(v, (list, tuple)) else v)
            for k, v in params.to_dict().items()}
