"""The ``umanip`` command line: curate bags offline, generate demonstrations, run the demo.

``umanip curate BAG_OR_DIR... --out DIR`` is the offline twin of the curator node's
``~/resolve_conflicts`` service; ``umanip demo`` reproduces the paper's two experiments.  Errors
in the input print one line naming the file or parameter and exit with status 1.
"""

import argparse
import atexit
import os
import sys
import threading
import time
from pathlib import Path

from umanip_ros.core.curation.params import (
    CurationParams, DEFAULTS, DESCRIPTIONS, VARIANTS)
from umanip_ros.core.data.schema import DEFAULT_ACTION, DEFAULT_STATE, SOURCE_TOPICS
from umanip_ros.core.errors import UmanipError
from umanip_ros.core.files import prepare_output, write_json

FORCE_HINT = 'pass --force to replace it'


class ProgressPrinter:
    """Training progress on stderr: one rewritten line on a terminal, a line per stage in logs."""

    def __init__(self, stream=None, min_interval_s=2.0):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.min_interval_s = min_interval_s
        self._last = {}

    def __call__(self, label, step, steps, loss, eta_s):
        text = f'  {label}: {step}/{steps} steps, loss {loss:.4g}, ETA {eta_s:.0f} s'
        if self.tty:
            end = '\n' if step == steps else ''
            self.stream.write('\r' + text.ljust(78) + end)
        else:
            now = time.monotonic()
            if step != steps and now - self._last.get(label, -1e9) < self.min_interval_s:
                return
            self._last[label] = now
            self.stream.write(text + '\n')
        self.stream.flush()


def log(line):
    print(line, flush=True)


def _params(args):
    values = CurationParams().to_dict()
    for name in ('tau', 'tau_factor', 'm', 'r', 'bandwidth', 'variant'):
        if getattr(args, name, None) is not None:
            values[name] = getattr(args, name)
    if getattr(args, 'seed', None) is not None:
        values['random_state'] = args.seed
    if getattr(args, 'state', None):
        values['state_names'] = args.state.split(',')
    if getattr(args, 'action', None):
        values['action_names'] = args.action.split(',')
    return CurationParams.from_dict(values)


def _source(args):
    """The bag source of the topic options: the iiwa 7's, poses from joint states if needed."""
    from umanip_ros.core.robot import iiwa7
    return iiwa7.bag_source(args.command_topic, args.pose_topic, args.joint_topic)


def cmd_curate(args):
    params, source = _params(args).validate(), _source(args)
    # Light to import: torch and scikit-learn are imported by ``curate``, with two jobs in two
    # processes side by side (``core.curation.parallel``).
    from umanip_ros.core.curation.pipeline import curate
    summary = curate(args.inputs, args.out, params, progress=ProgressPrinter(), log=log,
                     source=source, train_raw=not args.no_raw_policy, plots=not args.no_plots,
                     jobs=args.jobs)
    c = summary['counts']
    log(f'{c["resolved"]} conflict(s) resolved, {c["unresolved"]} unresolved; removed '
        f'{c["removed"]} of {c["samples"]} samples in {summary["durations"]["total_s"]:.1f} s')
    log(f'report: {Path(args.out) / "report.json"}')
    return 0


def cmd_export(args):
    from umanip_ros.core.curation.export import export
    state = args.state.split(',') if args.state else DEFAULT_STATE
    action = args.action.split(',') if args.action else DEFAULT_ACTION
    export(args.src, args.out, args.format, args.fps, args.episodes, args.task, state, action,
           _source(args), log=log)
    return 0


def cmd_generate(args):
    from umanip_ros.core.evaluation.experiment import write_demonstration_bags
    from umanip_ros.core.task.scenario import load_scenario
    from umanip_ros.core.teleop.teacher import generate_demonstrations
    scenario = load_scenario(args.scenario)
    out = prepare_output(args.out)
    demos = generate_demonstrations(scenario, n=args.demos, seed=args.seed)
    paths = write_demonstration_bags(demos, scenario, out, storage=args.storage)
    for d, p in zip(demos, paths):
        log(f'{p}: route {d.route}, {len(d)} samples')
    return 0


def cmd_scenarios(_args):
    from umanip_ros.core.task.scenario import list_scenarios, load_scenario
    for name in list_scenarios():
        sc = load_scenario(name)
        log(f'{name:24s} {sc.dims}-D {sc.demonstrations:3d} demos, routes '
            f'{", ".join(sc.route_names)}')
    return 0


def cmd_demo(args):
    if args.offline:
        return cmd_demo_offline(args)
    from umanip_ros import demo
    from umanip_ros.core.evaluation.results import PAPER_SCENARIOS
    from umanip_ros.core.task.scenario import load_scenario
    scenarios = [load_scenario(s) for s in (args.scenario or PAPER_SCENARIOS)]
    demo.check_scenarios(scenarios)
    out = prepare_output(args.out, replace=args.force, hint=FORCE_HINT)
    results = demo.run(scenarios, out, n_demos=args.demos, n_trials=args.trials,
                       params=_params(args), processes=args.processes,
                       domain_id=args.domain_id, record_rtf=args.record_rtf,
                       eval_rtf=args.eval_rtf, log=log)
    return _print_results(results, out)


def cmd_demo_offline(args):
    from umanip_ros.core.evaluation.experiment import run_scenario
    from umanip_ros.core.evaluation.results import PAPER_SCENARIOS
    from umanip_ros.core.task.scenario import load_scenario
    scenarios = [load_scenario(s) for s in (args.scenario or PAPER_SCENARIOS)]
    out = prepare_output(args.out, replace=args.force, hint=FORCE_HINT)
    params = _params(args)
    results = {'mode': 'offline point mass', 'parameters': params.to_dict(), 'scenarios': {}}
    t0 = time.monotonic()
    for sc in scenarios:
        results['scenarios'][sc.name] = run_scenario(
            sc, out / sc.name, n_demos=args.demos, n_trials=args.trials, params=params,
            log=log, progress=ProgressPrinter())
        write_json(out / 'results.json', results)
    results['duration_s'] = round(time.monotonic() - t0, 1)
    write_json(out / 'results.json', results)
    return _print_results(results, out)


def _print_results(results, out):
    from umanip_ros.core.evaluation.results import format_results
    log('')
    log(format_results(results))
    log('')
    log(f'results: {out / "results.json"} (plots under {out}/<scenario>/), '
        f'{results["duration_s"]:.0f} s')
    return 0


def _default(name):
    """A curation default as the help text shows it."""
    value = getattr(DEFAULTS, name)
    if isinstance(value, list):
        return ','.join(value)
    return f'{value:g}' if isinstance(value, float) else str(value)


def build_parser():
    parser = argparse.ArgumentParser(prog='umanip', description=__doc__.split('\n\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)

    def curation_options(p):
        for name in ('tau', 'tau_factor', 'm', 'r', 'bandwidth'):
            p.add_argument(f'--{name.replace("_", "-")}', type=float, dest=name,
                           help=f'{DESCRIPTIONS[name]} (default {_default(name)})')
        p.add_argument('--variant', choices=VARIANTS,
                       help=f'{DESCRIPTIONS["variant"]} (default {_default("variant")})')
        p.add_argument('--seed', type=int,
                       help=f'{DESCRIPTIONS["random_state"]} (default {_default("random_state")})')
        for option, name in (('--state', 'state_names'), ('--action', 'action_names')):
            p.add_argument(option, help=f'{DESCRIPTIONS[name]}, comma separated (default '
                                        f'{_default(name)})')

    def topic_options(p):
        for name, (default, what) in SOURCE_TOPICS.items():
            p.add_argument(f'--{name.replace("_", "-")}', default=default,
                           help=f'{what} (default {default})')

    p = sub.add_parser('curate', help='resolve the conflicts in recorded bags')
    p.add_argument('inputs', nargs='+', metavar='BAG_OR_DIR',
                   help='bag folders, .mcap / .db3 files, or folders of them')
    p.add_argument('--out', required=True, help='new or empty output folder')
    p.add_argument('--no-raw-policy', action='store_true',
                   help='do not train the comparison policy on all the data')
    p.add_argument('--no-plots', action='store_true', help='draw no figures')
    p.add_argument('--jobs', type=int, choices=(1, 2), default=2,
                   help='2: read, resolve and draw the figures in a second process while '
                        'this one trains the networks (default); 1: all in this one')
    curation_options(p)
    topic_options(p)
    p.set_defaults(func=cmd_curate)

    from umanip_ros.core.curation import export as ex
    p = sub.add_parser('export', help='write curated data for LeRobot or robomimic')
    p.add_argument('src', metavar='SRC', help='a curation output folder, or bags')
    p.add_argument('--format', choices=ex.FORMATS, required=True)
    p.add_argument('--out', required=True, help='new or empty output folder')
    p.add_argument('--fps', type=int, default=ex.DEFAULT_FPS,
                   help=f'frames per second (default {ex.DEFAULT_FPS})')
    p.add_argument('--episodes', choices=ex.LEROBOT_EPISODES, default='kept',
                   help='LeRobot: kept: every run of kept frames is an episode (default); '
                        'whole: whole demonstrations with a boolean keep feature')
    p.add_argument('--task', default=ex.DEFAULT_TASK, help='LeRobot task of every episode')
    for option, name in (('--state', 'state_names'), ('--action', 'action_names')):
        p.add_argument(option, help=f'{DESCRIPTIONS[name]} of bags, comma separated (default '
                                    f'{_default(name)}; a curation output uses its own)')
    topic_options(p)
    p.set_defaults(func=cmd_export)

    p = sub.add_parser('generate', help="record a scenario's scripted teacher into bags")
    p.add_argument('scenario', help='scenario name or YAML file')
    p.add_argument('--out', required=True)
    p.add_argument('--demos', type=int)
    p.add_argument('--seed', type=int)
    p.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser('scenarios', help='list the shipped scenarios')
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser('demo', help="reproduce the paper's experiments")
    p.add_argument('--scenario', action='append', help='scenario name or file (repeatable)')
    p.add_argument('--out', default='umanip_demo')
    p.add_argument('--demos', type=int, help="demonstrations per scenario (scenario's default)")
    p.add_argument('--trials', type=int, help="evaluation trials (scenario's default, 20)")
    p.add_argument('--force', action='store_true', help='replace an existing output folder')
    p.add_argument('--offline', action='store_true',
                   help='the point-mass version without ROS (seconds instead of minutes)')
    mode = p.add_mutually_exclusive_group()
    mode.add_argument('--processes', dest='processes', action='store_true', default=True,
                      help='run every node in a process of its own (default)')
    mode.add_argument('--embedded', dest='processes', action='store_false',
                      help='run every node in this process on one MultiThreadedExecutor '
                           '(all nodes share one interpreter lock, see docs/demo.md)')
    p.add_argument('--domain-id', type=int,
                   help='ROS_DOMAIN_ID of the demo and its nodes (default: a random free one)')
    p.add_argument('--record-rtf', type=float, default=4.0,
                   help='sim time / wall time while the teacher demonstrates (default 4)')
    p.add_argument('--eval-rtf', type=float, default=0.0,
                   help='sim time / wall time of the trials; 0: as fast as the machine can '
                        '(default)')
    curation_options(p)
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except UmanipError as err:
        print(f'umanip: error: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('umanip: interrupted', file=sys.stderr)
        return 130


def run():
    """The ``umanip`` executable: :func:`main`, then an exit that skips the interpreter's
    teardown.

    Tearing down the modules of torch, scikit-learn and matplotlib takes the interpreter most of
    a second after the job is done; the operating system frees the same memory at once.  What a
    normal exit does that matters still happens first: the threads that are not daemons are
    joined, the ``atexit`` handlers run (logging, multiprocessing, temporary folders) and the
    standard streams are flushed.  Every file the job writes is closed before :func:`main`
    returns.
    """
    try:
        code = main()
    except SystemExit as err:   # argparse: --help, usage errors
        code = err.code
    if code is None or isinstance(code, int):
        code = code or 0
    else:
        print(code, file=sys.stderr)
        code = 1
    for thread in threading.enumerate():    # as a normal exit does, before atexit
        if thread is not threading.current_thread() and not thread.daemon:
            thread.join()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            code = code or 1    # a closed pipe: what the interpreter would report, too
    os._exit(code)


if __name__ == '__main__':
    run()
