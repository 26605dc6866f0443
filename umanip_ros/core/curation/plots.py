"""The curation figures a person looks at to tune the method (the paper's Figures 5 to 7).

The estimated uncertainty over the state space, the detected conflict clusters, the KDE density
of each cluster's actions with the chosen action, and the policy's vector field before and after
curation.  They show the first two state and action dimensions.  matplotlib is imported on first
use, off-screen.
"""

from pathlib import Path
import textwrap

import numpy as np
from sklearn.neighbors import KernelDensity

#: The file of :func:`plot_vector_fields` in a curation's output folder.
VECTOR_FIELD = 'vector_field.png'


def pyplot():
    """matplotlib.pyplot on the off-screen Agg backend."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def draw_scenario(ax, scenario, view='xy'):
    """Obstacles, start region and goal of a scenario, in metres, seen from above (``view``
    'xy'; a 3-D scenario's obstacles with a height lighter) or, for a 3-D scenario, from the
    side ('xz': obstacles up to their top, walls to the top of the plot)."""
    if scenario is None:
        return
    from matplotlib.patches import Circle, Rectangle
    k = scenario.plane.scale
    xmin, xmax, ymin, ymax = scenario.bounds_m(axes=view)
    side = view != 'xy'
    i = 'xyz'.index(view[0])
    for ob in scenario.obstacles:
        c = scenario.to_plane(ob.center)
        h = ob.half_extent * k if ob.type == 'box' else np.full(2, ob.radius * k)
        color = '0.35' if ob.height is None else '0.6'
        if side:
            top = ymax if ob.height is None else scenario.height + ob.height * k
            ax.add_patch(Rectangle((c[i] - h[i], ymin), 2 * h[i], top - ymin, color=color,
                                   zorder=0))
        elif ob.type == 'box':
            ax.add_patch(Rectangle(c - h, *(2 * h), color=color, zorder=0))
        else:
            ax.add_patch(Circle(c, ob.radius * k, color=color, zorder=0))
    axes = [i, 2] if side else [0, 1]
    ax.add_patch(Circle(scenario.goal_center_m[axes], scenario.goal_radius_m, color='gold',
                        alpha=0.8, zorder=0))
    c = scenario.start_center_m[axes]
    h = np.append(scenario.start.half_extent, 0.0)[axes] * k
    ax.add_patch(Rectangle(c - h, *(2 * h), fill=False, ls='--', color='tab:green', zorder=0))
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)


def _axes(ax, dataset, title):
    ax.set_title(title)
    ax.set_xlabel(f'{dataset.state_names[0]}')
    if len(dataset.state_names) > 1:
        ax.set_ylabel(f'{dataset.state_names[1]}')
    ax.set_aspect('equal', adjustable='datalim')


def _margins(fig, left=0.15):
    """Fixed margins that fit the labels of these figures' sizes and fonts: ``tight_layout``
    measures every label instead, which costs more than drawing the figure."""
    fig.subplots_adjust(left=left, right=0.97, bottom=0.1, top=0.93, wspace=0.2)


def _xy(states):
    return states[:, 0], states[:, 1] if states.shape[1] > 1 else np.zeros(len(states))


def draw_uncertainty(ax, dataset, resolver, scenario=None):
    """Figure 5a on ``ax``: the uncertainty of each sample; returns the colour scale."""
    draw_scenario(ax, scenario)
    sc = ax.scatter(*_xy(dataset.states), c=resolver.uncertainty_, s=3, cmap='viridis')
    _axes(ax, dataset, 'Estimated aleatoric uncertainty')
    return sc


def draw_clusters(ax, dataset, resolver, scenario=None, title=None):
    """Figure 5b on ``ax``: all samples, the clusters coloured by what became of them, the
    removed crossed.

    Decided clusters (resolved or unresolved) get a colour and a legend entry each; the others
    (a turn or merge, one action choice, settled earlier) are drawn in grey, labelled by status.
    """
    plt = pyplot()
    draw_scenario(ax, scenario)
    ax.scatter(*_xy(dataset.states), s=2, color='tab:red', label='all samples')
    cmap = plt.get_cmap('tab10')
    decided = resolver.resolved_ + resolver.unresolved_
    for i, c in enumerate(decided):
        ax.scatter(*_xy(dataset.states[c.members]), s=6, color=cmap((i + 4) % 10),
                   label=f'cluster {c.label} ({len(c.members)}, pass {c.pass_index}): '
                         f'{c.status}')
    others = {}
    for c in resolver.clusters_:
        if c not in decided:
            others.setdefault(c.status, []).append(c.members)
    for k, (status, members) in enumerate(sorted(others.items())):
        ax.scatter(*_xy(dataset.states[np.concatenate(members)]), s=5,
                   color=str(0.35 + 0.2 * k), label=f'{len(members)} cluster(s): {status}')
    removed = ~resolver.keep_
    if removed.any():
        ax.scatter(*_xy(dataset.states[removed]), s=4, marker='x', color='k', alpha=0.3,
                   label=f'removed ({int(removed.sum())})')
    _axes(ax, dataset, title or f'Conflict clusters (DBSCAN), tau = {resolver.tau_:.3g}')


def plot_uncertainty(path, dataset, resolver, scenario=None):
    """Figure 5a: the uncertainty of each sample."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 5))
    sc = draw_uncertainty(ax, dataset, resolver, scenario)
    fig.colorbar(sc, ax=ax, label=f'uncertainty (tau = {resolver.tau_:.3g})')
    _margins(fig)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_clusters(path, dataset, resolver, scenario=None):
    """Figure 5b (:func:`draw_clusters`)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 5))
    draw_clusters(ax, dataset, resolver, scenario)
    ax.legend(fontsize=7, loc='best')
    _margins(fig)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_feedback(path, dataset, resolver, feedback, scenario=None):
    """The coach's picture of one update: Figures 5a and 5b side by side, with each conflict's
    action choices (arrows as long as their votes, the kept one green) and the coverage hints
    (yellow) on the clusters, and the update's summary as the title.  Written atomically.

    Drawn on a figure of its own, outside pyplot's global state: the coach draws in its worker
    thread while, in one process, the curator may draw with pyplot in another.
    """
    pyplot()   # the Agg backend
    from matplotlib.figure import Figure
    fig = Figure(figsize=(12, 5.4))
    left, right = fig.subplots(1, 2)
    sc = draw_uncertainty(left, dataset, resolver, scenario)
    fig.colorbar(sc, ax=left, label=f'uncertainty (tau = {resolver.tau_:.3g})')
    draw_clusters(right, dataset, resolver, scenario, title='Conflicts and coverage')
    span = float(np.ptp(dataset.states[:, :2], axis=0).max()) if len(dataset) else 1.0
    for c in feedback.conflicts:
        x, y = _xy(np.array([list(c.center.values())]))
        for ch in c.choices:
            v = np.resize(np.array(list(ch.action.values())[:2], dtype=np.float64), 2)
            v = v / (np.linalg.norm(v) or 1.0) * span * 0.04 * max(1, ch.votes)
            right.annotate('', (x[0] + v[0], y[0] + v[1]), (x[0], y[0]), arrowprops={
                               'color': 'tab:green' if ch.kept else 'tab:red', 'width': 2})
        right.annotate(f'{c.verdict} ({c.lead} ahead)', (x[0], y[0]), fontsize=8,
                       xytext=(8, -12), textcoords='offset points')
    for h in feedback.hints:
        pts = np.array([list(p.values()) for p in (h.path or [h.where])])
        px, py = _xy(pts)
        right.plot(px, py, color='gold', lw=4 if h.kind == 'route' else 0, marker='s',
                   ms=4 if h.kind == 'route' else 10, alpha=0.8)
    right.legend(fontsize=7, loc='best')
    fig.suptitle('\n'.join(textwrap.wrap(feedback.summary(), 150)), fontsize=9)
    fig.tight_layout()
    path = Path(path)
    tmp = path.with_name(path.stem + '.tmp' + path.suffix)
    fig.savefig(tmp, dpi=90)
    tmp.replace(path)
    return path


def plot_cluster_density(path, dataset, resolver, cluster):
    """Figure 6: the KDE over a cluster's actions, with the chosen action a_s and radius r."""
    plt = pyplot()
    an = resolver.action_normalizer_
    za = an.transform(dataset.actions[cluster.members])
    fig, ax = plt.subplots(figsize=(5.5, 5))
    kde = KernelDensity(bandwidth=resolver.bandwidth).fit(za)
    chosen = an.transform(cluster.chosen_action[None])[0]
    if za.shape[1] >= 2:
        lo, hi = za[:, :2].min(axis=0) - 0.5, za[:, :2].max(axis=0) + 0.5
        gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 60), np.linspace(lo[1], hi[1], 60))
        grid = np.zeros((gx.size, za.shape[1]))
        grid[:, 0], grid[:, 1] = gx.ravel(), gy.ravel()
        grid[:, 2:] = chosen[2:]
        dens = np.exp(kde.score_samples(grid)).reshape(gx.shape)
        im = ax.imshow(dens, origin='lower', extent=(lo[0], hi[0], lo[1], hi[1]),
                       cmap='magma', aspect='auto', interpolation='bilinear')
        fig.colorbar(im, ax=ax, label='density')
        ax.scatter(za[:, 0], za[:, 1], s=3, color='c', alpha=0.5, label='cluster actions')
        ax.add_patch(plt.Circle(chosen[:2], resolver.r, fill=False, color='lime', lw=1.5))
        ax.plot(*chosen[:2], marker='*', ms=14, color='lime', ls='',
                label='kept choice (r circle)')
        if cluster.votes is not None:
            modes = an.transform(cluster.modes)
            for k, n in enumerate(cluster.votes):
                if n:
                    ax.annotate(f'{n} demo(s)', modes[k, :2], color='w', fontsize=8,
                                xytext=(6, 6), textcoords='offset points')
        ax.set_ylabel(f'{dataset.action_names[1]} (normalised)')
    else:
        xs = np.linspace(za[:, 0].min() - 0.5, za[:, 0].max() + 0.5, 400)[:, None]
        ax.plot(xs[:, 0], np.exp(kde.score_samples(xs)))
        ax.axvline(chosen[0], color='g', label='chosen action a_s')
        ax.set_ylabel('density')
    ax.set_xlabel(f'{dataset.action_names[0]} (normalised)')
    tie = ' (a tie)' if cluster.tie else ''
    ax.set_title(f'Action density of cluster {cluster.label}: {cluster.n_choices} choices{tie}')
    ax.legend(fontsize=7, loc='upper right')
    _margins(fig)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_vector_fields(path, dataset, policies, keep, scenario=None, names=('raw', 'curated')):
    """Figure 7: the policies' velocity fields over the demonstrated area, side by side."""
    plt = pyplot()
    names = [n for n in names if n in policies]
    fig, axes = plt.subplots(1, len(names), figsize=(6 * len(names), 5), squeeze=False)
    s = dataset.states
    lo, hi = s[:, :2].min(axis=0), s[:, :2].max(axis=0)
    pad = 0.1 * (hi - lo)
    gx, gy = np.meshgrid(np.linspace(lo[0] - pad[0], hi[0] + pad[0], 25),
                         np.linspace(lo[1] - pad[1], hi[1] + pad[1], 25))
    grid = np.tile(s.mean(axis=0), (gx.size, 1))
    grid[:, 0], grid[:, 1] = gx.ravel(), gy.ravel()
    for ax, name in zip(axes[0], names):
        draw_scenario(ax, scenario)
        data = s if name == 'raw' else s[keep]
        ax.scatter(data[:, 0], data[:, 1], s=1, color='tab:red', alpha=0.4)
        v = policies[name].predict(grid)
        ax.quiver(gx, gy, v[:, 0].reshape(gx.shape), v[:, 1].reshape(gx.shape),
                  np.hypot(v[:, 0], v[:, 1]).reshape(gx.shape), cmap='viridis')
        _axes(ax, dataset, f'BC policy on the {name} demonstrations')
    _margins(fig, left=0.15 / len(names))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_curation(out_dir, dataset, resolver, scenario=None):
    """Write the figures of the curation itself into ``out_dir`` (uncertainty, clusters and the
    density of each decided cluster); returns their paths."""
    out = Path(out_dir)
    paths = [plot_uncertainty(out / 'uncertainty.png', dataset, resolver, scenario),
             plot_clusters(out / 'clusters.png', dataset, resolver, scenario)]
    for c in resolver.resolved_ + resolver.unresolved_:
        paths.append(plot_cluster_density(out / f'density_cluster_{c.label}.png', dataset,
                                          resolver, c))
    return paths


def plot_all(out_dir, dataset, resolver, policies, scenario=None):
    """Write every figure of a curation into ``out_dir``, the policies' vector fields last;
    returns their paths."""
    return [*plot_curation(out_dir, dataset, resolver, scenario),
            plot_vector_fields(Path(out_dir) / VECTOR_FIELD, dataset, policies, resolver.keep_,
                               scenario)]
