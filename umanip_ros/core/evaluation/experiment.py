"""The paper's experiments, reproduced offline on a point mass.

For each scenario: the scripted teacher records inconsistent demonstrations into bags (the same
schema the teleop relay writes), the curation pipeline resolves the conflicts, and four policies
are evaluated from the same start points:

- ``raw``: behavioural cloning (MSE) on every demonstration, what the paper starts from;
- ``paper``: BC on the data curated by the literal Algorithm 1 (``variant='paper'``);
- ``curated``: BC on the data curated by the default ``variant='consistent'``;
- ``mdn``: a mixture-density BC policy on the raw data, which needs no curation.
"""

import dataclasses
import time
from pathlib import Path

import numpy as np

from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.curation.pipeline import curate
from umanip_ros.core.data import bag_writer
from umanip_ros.core.data.schema import (
    DEFAULT_ACTION, DEFAULT_STATE, position_fields, TOOL_DOWN_QUAT)
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.evaluation.pointmass import evaluate
from umanip_ros.core.evaluation.results import (
    plot_trials, POLICIES, results_entry, train_mdn)
from umanip_ros.core.policy import load_policy
from umanip_ros.core.teleop.teacher import generate_demonstrations


def write_demonstration_bags(demos, scenario, session_dir, storage='mcap'):
    """Write each teacher demonstration as one bag of the bag schema (metres, m/s).

    The pose holds the demonstration's position, at the plane's height for a planar scenario,
    and the tool-down orientation; the twist its velocity.
    """
    session_dir = Path(session_dir)
    session_dir.mkdir(parents=True, exist_ok=True)
    paths, t0 = [], 1_700_000_000 * 10 ** 9
    for i, d in enumerate(demos):
        n = len(d)
        stamps = t0 + np.round(d.times_s * 1e9).astype(np.int64)
        dims = d.positions.shape[1]
        poses = np.zeros((n, 7))
        poses[:, 2] = scenario.height
        poses[:, :dims] = d.positions
        poses[:, 3:] = TOOL_DOWN_QUAT
        commands = np.zeros((n, 6))
        commands[:, :dims] = d.velocities
        paths.append(bag_writer.write_demonstration(session_dir / f'demo_{i:03d}', stamps, poses,
                                                    commands, storage=storage))
        t0 = int(stamps[-1]) + 10 ** 9
    return paths


def point_mass_params(params, scenario):
    """``params`` with the state and action of the point mass in ``scenario``: its position and
    velocity, ``x y`` / ``vx vy`` or in 3-D ``x y z`` / ``vx vy vz``.

    The evaluator feeds the policies exactly that state, so other fields than these or the
    defaults (which a 3-D scenario replaces) are refused.
    """
    state, action = position_fields(scenario.dims)
    for key, names, default in (('state_names', state, DEFAULT_STATE),
                                ('action_names', action, DEFAULT_ACTION)):
        given = tuple(getattr(params, key))
        if given not in (names, default):
            raise ConfigError(f'{key}: the point mass of scenario {scenario.name!r} has the '
                              f'fields {list(names)}, got {list(given)}')
    return dataclasses.replace(params, state_names=list(state), action_names=list(action))


def run_scenario(scenario, out_dir, n_demos=None, n_trials=None, seed=None, params=None,
                 log=None, progress=None):
    """Run one scenario end to end; returns its entry of ``results.json``."""
    log = log or (lambda line: None)
    params = point_mass_params(params or CurationParams(), scenario)
    out = Path(out_dir)
    t_start = time.monotonic()
    demos = generate_demonstrations(scenario, n=n_demos, seed=seed)
    for i, d in enumerate(demos):
        log(f'[{scenario.name}] demonstration {i + 1}/{len(demos)}: route {d.route}, '
            f'{len(d)} samples, {d.times_s[-1]:.1f} s')
    session = out / 'demos'
    write_demonstration_bags(demos, scenario, session)

    summaries = {}
    for variant, train_raw in (('consistent', True), ('paper', False)):
        log(f'[{scenario.name}] curating with variant={variant!r}')
        p = CurationParams(**{**params.to_dict(), 'variant': variant})
        summaries[variant] = curate([session], out / f'curated_{variant}', p, progress=progress,
                                    log=lambda line: log(f'[{scenario.name}]   {line}'),
                                    train_raw=train_raw, scenario=scenario)
    curated_dir = out / 'curated_consistent'
    policies = {'raw': load_policy(curated_dir / 'policy_raw'),
                'paper': load_policy(out / 'curated_paper' / 'policy'),
                'curated': load_policy(curated_dir / 'policy')}
    log(f'[{scenario.name}] training the mixture-density policy on the raw data')
    policies['mdn'] = train_mdn(session, params, out, progress)

    evaluations = {}
    for name in POLICIES:
        result = evaluate(policies[name].predict, scenario, n_trials=n_trials)
        evaluations[name] = result
        for k, outcome in enumerate(result.outcomes):
            stall = ' (stalled)' if result.stalled[k] else ''
            log(f'[{scenario.name}] {name:8s} trial {k + 1:2d}/{result.trials}: {outcome}{stall}')
    plot = plot_trials(out / 'trials.png', scenario, evaluations)
    counts = summaries['consistent']['counts']
    paper = summaries['paper']['counts']
    return results_entry(
        scenario, counts, len(demos), evaluations, routes=[d.route for d in demos],
        paper_variant={'clusters': paper['conflict_clusters'], 'removed': paper['removed']},
        outputs={'demos': str(session), 'trials_plot': str(plot),
                 **{v: str(out / f'curated_{v}') for v in summaries}},
        duration_s=round(time.monotonic() - t_start, 1))
