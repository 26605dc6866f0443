"""The experiments' results: the paper's numbers, one scenario's entry, the table, the figure.

The offline experiment (:mod:`.experiment`) and the ROS demo (``umanip_ros.demo``) both record
demonstrations, curate them, train the mixture-density baseline on the raw data with
:func:`train_mdn` and evaluate every policy; :func:`results_entry` makes one scenario's entry of
their ``results.json``, :func:`format_results` prints it beside the paper's success rates and
:func:`plot_trials` draws the trials.
"""

from pathlib import Path

from umanip_ros.core.curation.plots import draw_scenario, pyplot
from umanip_ros.core.data import bag_reader
from umanip_ros.core.policy import MDNPolicy

#: Every policy an experiment may evaluate, in table order: BC on the raw data, on the literal
#: Algorithm 1's curation, on the default curation, and the mixture-density BC on the raw data.
POLICIES = ('raw', 'paper', 'curated', 'mdn')

#: Section IV of the paper: success over 20 real-robot trials.
PAPER_RESULTS = {'one_obstacle': {'raw': 0.60, 'curated': 1.00},
                 'two_obstacles': {'raw': 0.00, 'curated': 1.00}}
#: The paper's two experiments: what both demos run by default.
PAPER_SCENARIOS = tuple(PAPER_RESULTS)

#: What ``results.json`` keeps of each policy's evaluation.
RESULT_KEYS = ('trials', 'successes', 'collisions', 'timeouts', 'stalls', 'success_rate',
               'outcomes', 'durations_s', 'starts')


def train_mdn(session, params, out_dir, progress=None):
    """The mixture-density policy on the raw demonstrations of ``session``.

    Saved in ``out_dir/policy_mdn``; ``params`` (CurationParams) give the state and action
    fields and the seed.  The mixture keeps its own step budget: ``policy_steps`` is sized for
    the BC policy, which converges faster.
    """
    dataset = bag_reader.read_dataset([session], tuple(params.state_names),
                                      tuple(params.action_names))
    policy = MDNPolicy(random_state=params.random_state, progress=progress).fit(
        dataset.states, dataset.actions, state_names=dataset.state_names,
        action_names=dataset.action_names)
    policy.save(Path(out_dir) / 'policy_mdn')
    return policy


def results_entry(scenario, counts, demonstrations, evaluations, **extra):
    """One scenario's entry of ``results.json``.

    Parameters
    ----------
    scenario : Scenario
    counts : mapping
        The curation's ``conflict_clusters``, ``removed`` and ``samples``.
    demonstrations : int
    evaluations : dict of str to EvaluationResult
    **extra
        Further keys of the entry (outputs, durations, ...).
    """
    return {
        'clusters': counts['conflict_clusters'],
        'removed': counts['removed'],
        'samples': counts['samples'],
        'demonstrations': demonstrations,
        'policies': {name: {k: v for k, v in r.to_dict().items() if k in RESULT_KEYS}
                     for name, r in evaluations.items()},
        'paper_results': PAPER_RESULTS.get(scenario.name),
        **extra,
    }


def format_results(results):
    """``results.json`` as a plain-text table, the paper's success rates beside ours.

    One row per policy of :data:`POLICIES` that a scenario has, then the curation's counts
    (with the paper variant's, where the offline experiment ran it).
    """
    head = (f'{"scenario":15s} {"policy":8s} {"success":>8s} {"collis.":>8s} {"timeout":>8s} '
            f'{"(stall)":>8s} {"paper":>6s}')
    lines = [head, '-' * len(head)]
    for name, entry in results['scenarios'].items():
        paper = entry.get('paper_results') or {}
        for policy in POLICIES:
            r = entry['policies'].get(policy)
            if r is None:
                continue
            ref = paper.get(policy)
            ref = f'{ref:6.0%}' if ref is not None else '     -'
            lines.append(f'{name:15s} {policy:8s} {r["successes"]:>3d}/{r["trials"]:<4d} '
                         f'{r["collisions"]:>8d} {r["timeouts"]:>8d} {r.get("stalls", 0):>8d} '
                         f'{ref}')
        pv = entry.get('paper_variant')   # the offline experiment runs Algorithm 1 as well
        clusters = f'{entry["clusters"]}' + (f' (paper variant {pv["clusters"]})' if pv else '')
        removed = f'{entry["removed"]}' + (f' (paper variant {pv["removed"]})' if pv else '')
        lines.append(f'{"":15s} clusters: {clusters}, removed {removed} of {entry["samples"]} '
                     f'samples ({entry["demonstrations"]} demonstrations)')
    return '\n'.join(lines)


def plot_trials(path, scenario, evaluations):
    """The evaluation trials' paths over the scenario, one panel per policy.

    Seen from above; a 3-D scenario gets a second row with the side view (x-z).
    """
    plt = pyplot()
    names = list(evaluations)
    heights = [4.4]
    views = ('xy',)
    if scenario.dims == 3:
        # Rows as high as their views are at equal scale, plus the title and labels.
        views = ('xy', 'xz')
        heights = []
        for view in views:
            x0, x1, y0, y1 = scenario.bounds_m(axes=view)
            heights.append(4.2 * (y1 - y0) / (x1 - x0) + 1.0)
    fig, axes = plt.subplots(len(views), len(names), figsize=(4.2 * len(names), sum(heights)),
                             squeeze=False, gridspec_kw={'height_ratios': heights})
    colors = {'success': 'tab:green', 'collision': 'tab:red', 'timeout': 'tab:blue'}
    for row, view in zip(axes, views):
        j = 'xyz'.index(view[1])
        for ax, name in zip(row, names):
            result = evaluations[name]
            draw_scenario(ax, scenario, view)
            for p, outcome in zip(result.paths, result.outcomes):
                ax.plot(p[:, 0], p[:, j], color=colors[outcome], lw=1)
            ax.set_title(f'{name}: {result.successes}/{result.trials} reached the goal'
                         if view == 'xy' else f'{name}: side view')
            ax.set_aspect('equal')
            ax.set_xlabel('x [m]')
        row[0].set_ylabel(f'{view[1]} [m]')
    handles = [plt.Line2D([], [], color=c, label=o) for o, c in colors.items()]
    fig.legend(handles=handles, loc='lower center', ncol=3)
    fig.tight_layout(rect=(0, 0.06 * 4.4 / sum(heights), 1, 1))   # the legend below
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
