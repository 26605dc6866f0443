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
from umanip_ros.core.forked import ForkedCall, can_fork
from umanip_ros.core.policy import BCPolicy
from umanip_ros.core.robot import iiwa7

#: How much lower the priority of ``curate(jobs=2)``'s comparison policy is (``os.nice``): on
#: two cores the job ended sooner so than at the same priority, or with the policy trained
#: here after the curated one.
RAW_NICE = 10


def curate(paths, out_dir, params=None, progress=None, log=None, train_raw=True, scenario=None,
           source=None, root=None, plots=True, jobs=1):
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
    jobs : int
        2: read, resolve and draw in a forked worker process while this one imports torch and
        trains the networks (:mod:`.parallel`), and the comparison policy in a third; the
        outputs are the same as with 1.  Only where :func:`forked.can_fork` allows it: a
        process of one thread (the ``umanip`` command line, not a node) on two cores or more;
        elsewhere the job runs in this process and logs why.
    """
    params = (params or CurationParams()).validate()
    source = source or iiwa7.bag_source()
    log = log or (lambda line: None)
    durations = {}
    t_all = time.monotonic()
    paths = [paths] if isinstance(paths, (str, Path)) else list(paths)
    worker = raw_job = None
    try:
        if jobs > 1 and _may_fork(log):
            from umanip_ros.core.curation import parallel
            worker = parallel.Worker(paths, params, source, root, scenario, plots, log, progress)
            bags, dataset, durations['read_s'] = worker.read()
        else:
            bags, dataset, durations['read_s'] = bag_reader.read_session(
                paths, params.state_names, params.action_names, source, root)
        log(f'read {len(dataset)} samples in {dataset.n_episodes} demonstrations from '
            f'{len(bags)} bag(s)' + (' (in a second process)' if worker else ''))
        if root is not None:
            refuse_outside(root, out_dir)
        out = prepare_output(out_dir, [*paths, *bags])
        saved = {'curated': out / 'policy'}
        if train_raw:
            saved['raw'] = out / 'policy_raw'

        if worker is not None and train_raw:
            # On the second core while the worker waits for the networks; at a lower
            # priority, since the networks the worker waits for are the critical path.
            raw_job = ForkedCall(_raw_job, params, dataset, saved['raw'], progress,
                                 name='comparison policy', nice=RAW_NICE)
        if worker is not None:
            resolver, durations['resolve_s'] = worker.resolve(out)
        else:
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

        policies = {}
        policies['curated'], durations['train_policy_s'] = _fit_policy(
            params, dataset, keep, saved['curated'], progress, 'policy (curated)')
        if raw_job is not None:
            durations['train_raw_policy_s'] = raw_job.result()
        elif train_raw:
            policies['raw'], durations['train_raw_policy_s'] = _fit_policy(
                params, dataset, None, saved['raw'], progress, 'policy (raw)')
        if worker is not None and plots:
            worker.policies_saved(saved)

        t = time.monotonic()
        curated_bags = bag_writer.write_curated(dataset, keep, out / 'bags',
                                                source.command_topic, root)
        durations['write_bags_s'] = time.monotonic() - t
        outputs = {'bags': [str(p) for p in curated_bags], 'policy': str(saved['curated']),
                   'keep_mask': str(keep_mask.write_keep_mask(out / keep_mask.KEEP_MASK,
                                                              dataset, keep)),
                   'plots': []}
        if train_raw:
            outputs['policy_raw'] = str(saved['raw'])
        if worker is not None:
            outputs['plots'], side_durations = worker.figures()
            durations.update(side_durations)
        elif plots:
            t = time.monotonic()
            from umanip_ros.core.curation.plots import plot_all
            outputs['plots'] = [str(p) for p in plot_all(out, dataset, resolver, policies,
                                                         scenario=scenario)]
            durations['plots_s'] = time.monotonic() - t
        log('trained the policy on the curated data'
            + (' and on the raw data' if train_raw else '')
            + (' (the raw one in a third process)' if raw_job else '')
            + ('; resolved and drew the figures in a second process' if worker else ''))
    finally:
        for job in (raw_job, worker):
            if job is not None:
                job.cancel()
    durations['total_s'] = time.monotonic() - t_all
    summary = report.build_report([str(b) for b in bags], params, dataset, resolver,
                                  outputs, durations)
    summary['source'] = source.topics()
    summary['jobs'] = 1 if worker is None else 2
    outputs['report'] = str(write_json(out / 'report.json', summary))
    return summary


def _fit_policy(params, dataset, keep, path, progress, label):
    """The BC policy on the samples ``keep`` selects (all with None), saved to ``path``;
    returns it and the seconds it took."""
    t = time.monotonic()
    states, actions = ((dataset.states, dataset.actions) if keep is None
                       else (dataset.states[keep], dataset.actions[keep]))
    policy = BCPolicy(steps=params.policy_steps, random_state=params.random_state,
                      progress=_label(progress, label)).fit(
        states, actions, state_names=dataset.state_names, action_names=dataset.action_names)
    policy.save(path)
    return policy, time.monotonic() - t


def _may_fork(log):
    if can_fork():
        return True
    log('running in one process: a second one is forked only from a process of one thread on '
        'a machine of two cores or more')
    return False


def _raw_job(_inbox, params, dataset, path, progress):
    """The comparison policy in a child of ``curate(jobs=2)``: the seconds it took."""
    return _fit_policy(params, dataset, None, path, progress, 'policy (raw)')[1]


def _label(progress, label):
    if progress is None:
        return None
    return lambda _label, step, steps, loss, eta: progress(label, step, steps, loss, eta)
