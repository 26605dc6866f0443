"""The curation report: ``report.json`` and the summary the curator node answers with.

:func:`build_report` keeps everything worth keeping about one curation as plain JSON types;
:func:`reply_summary` is the part of it that ``/curator/resolve_conflicts`` sends back.  The
figures are :mod:`umanip_ros.core.curation.plots`.
"""

import numpy as np

REPORT_VERSION = 2


def build_report(inputs, params, dataset, resolver, outputs, durations):
    """Everything worth keeping about one curation, as plain JSON types."""
    keep = resolver.keep_
    per_demo = []
    for e in range(dataset.n_episodes):
        rows = dataset.episodes == e
        removed_rows = np.flatnonzero(rows & ~keep)
        per_demo.append({
            'demonstration': e,
            'source': dataset.sources[e] if e < len(dataset.sources) else '',
            'samples': int(rows.sum()),
            'removed': int(len(removed_rows)),
            'removed_stamps_ns': [int(dataset.stamps_ns[removed_rows[0]]),
                                  int(dataset.stamps_ns[removed_rows[-1]])]
            if len(removed_rows) else [],
        })
    return {
        'version': REPORT_VERSION,
        'inputs': list(inputs),
        'parameters': params.to_dict(),
        'state_names': list(dataset.state_names),
        'action_names': list(dataset.action_names),
        'counts': {
            'samples': int(len(dataset)),
            'demonstrations': int(dataset.n_episodes),
            'uncertain': int(resolver.uncertain_.sum()),
            'clusters': int(len(resolver.clusters_)),
            'conflict_clusters': int(len(resolver.conflict_clusters_)),
            'resolved': int(len(resolver.resolved_)),
            'unresolved': int(len(resolver.unresolved_)),
            'removed': int((~keep).sum()),
            'kept': int(keep.sum()),
        },
        'tau': float(resolver.tau_),
        'noise_floor': float(resolver.noise_floor_),
        'eps': float(resolver.eps_),
        'passes': resolver.passes_,
        'clusters': [c.to_dict() for c in resolver.clusters_],
        'unresolved': [{'label': c.label, 'reason': c.reason, 'summary': c.summary()}
                       for c in resolver.unresolved_],
        'rejected_demonstrations': {str(e): int(lab) for e, lab in
                                    sorted(resolver.rejected_.items())},
        'removed_per_demonstration': per_demo,
        'outputs': outputs,
        'durations': {k: round(float(v), 3) for k, v in durations.items()},
    }


def reply_summary(summary, bag, out):
    """What ``/curator/resolve_conflicts`` answers: the essentials of a :func:`build_report`."""
    counts = summary['counts']
    return {
        'bag_path': str(bag),
        'output_dir': str(out),
        'samples': counts['samples'],
        'demonstrations': counts['demonstrations'],
        'removed': counts['removed'],
        'kept': counts['kept'],
        'conflict_clusters': counts['conflict_clusters'],
        'resolved': counts['resolved'],
        'unresolved': summary['unresolved'],
        'tau': summary['tau'],
        'clusters': summary['clusters'],
        'removed_per_demonstration': summary['removed_per_demonstration'],
        'policy': summary['outputs']['policy'],
        'outputs': summary['outputs'],
        'durations': summary['durations'],
    }
