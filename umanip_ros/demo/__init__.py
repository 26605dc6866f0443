"""``umanip demo``: the paper's experiments end to end over real ROS 2 topics, in simulation.

For each scenario the demo starts the graph (``iiwa_sim`` publishing ``/clock`` faster than real
time, ``ee_pose``, ``scripted_teacher``, ``teleop_relay``, ``coach`` and ``curator``, every node on
sim time), lets the scripted teacher record the demonstrations through the relay's buttons (the
coach's feedback after each goes into the log, its last report into ``results.json``), calls
``/curator/resolve_conflicts`` on the recorded session (which trains the behavioural-cloning
policies on the curated and on the raw data), trains a mixture-density policy on the raw data, and
then drives the simulated arm with the ``policy`` node from the evaluator's start points:
``/iiwa_sim/reset`` puts the arm at a start, ``/policy/enable`` switches the policy on, and a trial
ends at the goal (success), at the first contact on ``/lbr/sim/contact`` (collision) or after
``evaluation.timeout_s`` of sim time (timeout; :mod:`umanip_ros.core.evaluation.trials`). The nodes
run as separate processes (the default: each node has an interpreter of its own, so the graph uses
every core) or all in this process on one :class:`MultiThreadedExecutor` (``--embedded``). The demo
uses its own ``ROS_DOMAIN_ID`` and keeps discovery on the loopback interface, for itself and its
child processes.  ``iiwa_sim`` behaves like the FRI driver (twists read in the flange frame, no
hold, no clamp); the relay and the policy node hold the plane and the tool themselves and send in
the driver's frame.  The relay stays out of the evaluation graph, so the policy node drives alone
there (``relay_node`` empty).
"""

import time
from pathlib import Path
from types import SimpleNamespace

from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.evaluation.results import plot_trials, results_entry
from umanip_ros.core.files import write_json
from umanip_ros.demo.graph import DOMAIN_IDS, set_ros_environment
from umanip_ros.demo.phases import evaluate_policies, record_and_curate


def check_scenarios(scenarios):
    """Raise :class:`ConfigError` for a 3-D scenario: the simulated arm holds the plane."""
    for sc in scenarios:
        sc.require_planar('the ROS demo (umanip demo; umanip demo --offline runs 3-D ones)')


def run(scenarios, out, n_demos=None, n_trials=None, params=None, processes=True,
        domain_id=None, record_rtf=4.0, eval_rtf=0.0, log=print):
    """Run the demo on ``scenarios`` (Scenario objects); returns the ``results.json`` dict.

    Planar scenarios only (:func:`check_scenarios`).
    """
    check_scenarios(scenarios)
    params = params or CurationParams()
    domain = set_ros_environment(domain_id)
    opts = SimpleNamespace(processes=processes, record_rtf=record_rtf, eval_rtf=eval_rtf)
    out = Path(out)
    results = {'mode': 'ros graph, ' + ('separate processes' if processes else 'one process'),
               'domain_id': domain, 'parameters': params.to_dict(), 'scenarios': {}}
    log(f'ROS_DOMAIN_ID={domain}, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; nodes in '
        f'{"separate processes" if processes else "this process"}')
    if not processes:
        log('note: in one process all nodes share one interpreter lock, and on a small machine '
            'the pose stream can fall behind the simulator (docs/demo.md); this run: recording '
            f'x{record_rtf:g}, trials {"unpaced" if eval_rtf <= 0 else f"x{eval_rtf:g}"} '
            '(--record-rtf, --eval-rtf slow it down)')
    t_all = time.monotonic()
    for sc in scenarios:
        t = time.monotonic()
        sc_out = out / sc.name
        sc_out.mkdir(parents=True, exist_ok=True)
        demos = sc.demonstrations if n_demos is None else int(n_demos)
        summary, models, n_bags, coach, mdn = record_and_curate(sc, sc_out, demos, params,
                                                                opts, log)
        t_record = time.monotonic() - t
        try:
            evaluations, rtf = evaluate_policies(sc, sc_out, models, n_trials, opts, log,
                                                 pending={'mdn': mdn})
        finally:
            mdn.cancel()    # stops it if the evaluation failed before it was needed
        plot = plot_trials(sc_out / 'trials.png', sc, evaluations)
        results['scenarios'][sc.name] = results_entry(
            sc, summary, n_bags, evaluations,
            real_time_factor={'evaluation': {k: round(v, 2) for k, v in rtf.items()}},
            coach=coach,
            outputs={'demos': str(sc_out / 'demos'), 'curated': summary['output_dir'],
                     'plots': summary['outputs'].get('plots', []),
                     'trials_plot': str(plot), 'models': models},
            duration_s={'record_and_curate': round(t_record, 1),
                        'total': round(time.monotonic() - t, 1)})
        write_json(out / 'results.json', results)
    results['duration_s'] = round(time.monotonic() - t_all, 1)
    write_json(out / 'results.json', results)
    return results


__all__ = ['check_scenarios', 'run', 'set_ros_environment', 'DOMAIN_IDS']
