"""The curation job: bags in, curated bags, report, plots and retrained policy out.

``umanip curate`` and the curator node's ``~/resolve_conflicts`` service both call :func:`curate`.
It reads its inputs and never writes next to them; everything goes under ``out_dir``::

    out_dir/
      bags/<bag name>/    curated bags: the same schema, the command topic holds the kept samples
      policy/             BC policy trained on the curated data (config.json + weights.safetensors)
      policy_raw/         the same policy trained on all data, for comparison
      report.json         inputs, parameters, counts, clusters, removed samples per demonstration
      keep_mask.csv       per sample: demonstration, bag, log time, kept (``data.keep_mask``)
      *.png               uncertainty, clusters, action densities, vector fields
"""

import time
from pathlib import Path

from umanip_ros.core.curation import report
from umanip_ros.core.curation.params import CurationParams
from umanip_ros.core.curation.resolver import ConflictResolver
from umanip_ros.core.data import bag_reader, bag_writer, keep_mask
from umanip_ros.core.files import prepare_output, refuse_outside, write_json
from umanip_ros.core.policy import BCPolicy
from umanip_ros.core.robot import iiwa7


def curate(paths, out_dir, params=None, progress=None, log=None, train_raw=True, scenario=None,
           source=None, root=None, plots=True):
    """Run the whole pipeline and return a summary dict (also saved in ``report.json``).

    Parameters
    ----------
    paths : list of path-like
        Bags, or folders of bags (a recorded session).
    out_dir : path-like
        New or empty folder for the outputs.
    params : CurationParams, optional
    progress : callable, optional
        Training progress, ``progress(label, step, steps, loss, eta_s)``.
    log : callable, optional
        ``log(str)`` for one line per stage.
    train_raw : bool
        Also train the comparison policy on all data.
    scenario : Scenario, optional
        Drawn under the plots when the data come from a known scenario.
    source : BagSource, optional
        Where the bags hold the samples (default: the schema's topics, the iiwa 7's joint
        states where a bag has no poses).
    root : path, optional
        The sandbox: every file read or written must resolve inside this folder.
    plots : bool
        Draw the figures (a second or two of the job, most of it matplotlib's start-up).
    """
    params = (params or CurationParams()).validate()
    source = source or iiwa7.bag_source()
    log = log or (lambda line: None)
    durations = {}
    t_all = time.monotonic()

    t = time.monotonic()
    paths = [paths] if isinstance(paths, (str, Path)) else list(paths)
    bags = bag_reader.find_bags(paths, root)
    dataset = bag_reader.read_dataset(bags, state_names=tuple(params.state_names),
                                      action_names=tuple(params.action_names), source=source,
                                      root=root)
    durations['read_s'] = time.monotonic() - t
    log(f'read {len(dataset)} samples in {dataset.n_episodes} demonstrations from '
        f'{len(bags)} bag(s)')
    if root is not None:
        refuse_outside(root, out_dir)
    out = prepare_output(out_dir, [*paths, *bags])

    t = time.monotonic()
    resolver = ConflictResolver.from_params(params, progress=progress, log=log).fit(
        dataset.states, dataset.actions, dataset.episodes)
    durations['resolve_s'] = time.monotonic() - t
    keep = resolver.keep_
    log(f'tau {resolver.tau_:.3g} (noise floor {resolver.noise_floor_:.3g}); '
        f'{len(resolver.resolved_)} conflict(s) resolved; removed {int((~keep).sum())} '
        f'of {len(keep)} samples')
    for cluster in resolver.unresolved_:
        log(f'WARNING: {cluster.summary()}')

    t = time.monotonic()
    curated_bags = bag_writer.write_curated(dataset, keep, out / 'bags', source.command_topic,
                                            root)
    durations['write_bags_s'] = time.monotonic() - t

    t = time.monotonic()
    policies = {'curated': BCPolicy(steps=params.policy_steps, random_state=params.random_state,
                                    progress=_label(progress, 'policy (curated)')).fit(
        dataset.states[keep], dataset.actions[keep],
        state_names=dataset.state_names, action_names=dataset.action_names)}
    policies['curated'].save(out / 'policy')
    durations['train_policy_s'] = time.monotonic() - t
    if train_raw:
        t = time.monotonic()
        policies['raw'] = BCPolicy(steps=params.policy_steps, random_state=params.random_state,
                                   progress=_label(progress, 'policy (raw)')).fit(
            dataset.states, dataset.actions,
            state_names=dataset.state_names, action_names=dataset.action_names)
        policies['raw'].save(out / 'policy_raw')
        durations['train_raw_policy_s'] = time.monotonic() - t
    log('trained the policy on the curated data' + (' and on the raw data' if train_raw else ''))

    t = time.monotonic()
    outputs = {'bags': [str(p) for p in curated_bags], 'policy': str(out / 'policy'),
               'keep_mask': str(keep_mask.write_keep_mask(out / keep_mask.KEEP_MASK, dataset,
                                                          keep))}
    if train_raw:
        outputs['policy_raw'] = str(out / 'policy_raw')
    if plots:
        from umanip_ros.core.curation.plots import plot_all
        outputs['plots'] = [str(p) for p in plot_all(out, dataset, resolver, policies,
                                                     scenario=scenario)]
    else:
        outputs['plots'] = []
    durations['plots_s'] = time.monotonic() - t
    durations['total_s'] = time.monotonic() - t_all
    summary = report.build_report([str(b) for b in bags], params, dataset, resolver,
                                  outputs, durations)
    summary['source'] = source.topics()
    outputs['report'] = str(write_json(out / 'report.json', summary))
    return summary


def _label(progress, label):
    if progress is None:
        return None
    return lambda _label, step, steps, loss, eta: progress(label, step, steps, loss, eta)
