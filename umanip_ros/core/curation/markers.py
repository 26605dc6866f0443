"""The coach's RViz markers as plain data: what to draw, where, how big, in which colour.

:func:`marker_specs` turns a :class:`~.feedback.Feedback` into a list of :class:`MarkerSpec`
(no message classes here); the coach node converts each into a ``visualization_msgs/Marker`` of
the same type in the pose frame.  Namespaces, so that RViz can show or hide each:

- ``uncertain``: the samples above tau (points);
- ``clusters``: each conflict's samples (a sphere list) coloured by its verdict (a tie red, a
  weak majority orange, a clear one green, settled or decided by samples grey), with a label;
- ``choices``: an arrow per action choice from the conflict's centre along the choice's linear
  velocity, its length growing with the demonstrations that took it (kept choice green);
- ``coverage``: a cube per start cell and a line per route stretch that few demonstrations
  cover (yellow), each labelled with its count.

Sizes are in metres, derived from the DBSCAN radius in the pose frame, so the markers scale with
the demonstrations they describe.
"""

from dataclasses import dataclass

import numpy as np

from umanip_ros.core.curation.feedback import CLEAR, ROUTE, START, TIE, WEAK

COLORS = {
    TIE: (0.9, 0.1, 0.1, 0.9), WEAK: (1.0, 0.55, 0.0, 0.9), CLEAR: (0.1, 0.7, 0.2, 0.9),
    'other': (0.55, 0.55, 0.55, 0.9), 'uncertain': (0.6, 0.2, 0.8, 0.6),
    'kept': (0.1, 0.8, 0.2, 1.0), 'rejected': (0.85, 0.15, 0.15, 1.0),
    'coverage': (1.0, 0.85, 0.0, 0.5), 'text': (1.0, 1.0, 1.0, 1.0),
}
#: Arrow length per demonstration, in DBSCAN radii, and the shortest arrow.
ARROW_PER_DEMO = 0.25
ARROW_MIN = 0.5


@dataclass
class MarkerSpec:
    """One marker: ``type`` is ``points``, ``sphere_list``, ``arrow``, ``cube``,
    ``line_strip`` or ``text``; ``points`` (k, 3) in metres (an arrow's start and end, a cube's
    or text's position); ``scale`` as in ``visualization_msgs/Marker``."""

    ns: str
    id: int
    type: str
    points: np.ndarray
    scale: tuple
    color: tuple
    text: str = ''


def marker_specs(feedback):
    """The markers of one update (see the module docstring); empty without demonstrations."""
    if not feedback.demonstrations:
        return []
    r = feedback.radius_m or 0.01
    out = []
    if feedback.uncertain_xyz is not None and len(feedback.uncertain_xyz):
        out.append(MarkerSpec('uncertain', 0, 'points', feedback.uncertain_xyz,
                              (0.1 * r, 0.1 * r, 0.0), COLORS['uncertain']))
    for i, c in enumerate(feedback.conflicts):
        color = COLORS.get(c.verdict, COLORS['other'])
        out.append(MarkerSpec('clusters', 2 * i, 'sphere_list', c.members_xyz,
                              (0.15 * r,) * 3, color))
        out.append(MarkerSpec('clusters', 2 * i + 1, 'text', (c.xyz + [0, 0, r])[None],
                              (0, 0, 0.4 * r), COLORS['text'],
                              f'{c.verdict}: ' + ' against '.join(
                                  str(ch.votes) for ch in c.choices)))
        for k, ch in enumerate(c.choices):
            length = r * max(ARROW_MIN, ARROW_PER_DEMO * max(ch.votes, len(ch.demonstrations)))
            if not np.any(ch.direction):
                continue
            out.append(MarkerSpec('choices', 100 * i + k, 'arrow',
                                  np.stack([c.xyz, c.xyz + length * ch.direction]),
                                  (0.08 * r, 0.16 * r, 0.2 * r),
                                  COLORS['kept' if ch.kept else 'rejected']))
    for j, h in enumerate(feedback.hints):
        if h.kind == START:
            out.append(MarkerSpec('coverage', 2 * j, 'cube', h.xyz[:1], (r, r, 0.1 * r),
                                  COLORS['coverage']))
        elif h.kind == ROUTE:
            out.append(MarkerSpec('coverage', 2 * j, 'line_strip', h.xyz, (0.3 * r, 0, 0),
                                  COLORS['coverage']))
        label = (h.xyz[len(h.xyz) // 2] + [0, 0, 0.5 * r])[None]
        out.append(MarkerSpec('coverage', 2 * j + 1, 'text', label, (0, 0, 0.3 * r),
                              COLORS['coverage'], f'{h.covered_by} demo(s)'))
    return out
