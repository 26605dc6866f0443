"""The coach's marker specs (:mod:`umanip_ros.core.curation.markers`) as a MarkerArray.

The companion of :mod:`umanip_ros.nodes.convert` for ``visualization_msgs``: each
:class:`~umanip_ros.core.curation.markers.MarkerSpec` becomes one ``Marker`` of its type in
``frame_id``, after a ``DELETEALL`` that clears the previous update's markers in RViz.
"""

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from umanip_ros.core.data.schema import POSE_FRAME

TYPES = {'points': Marker.POINTS, 'sphere_list': Marker.SPHERE_LIST, 'arrow': Marker.ARROW,
         'cube': Marker.CUBE, 'line_strip': Marker.LINE_STRIP,
         'text': Marker.TEXT_VIEW_FACING}
#: Types placed by their pose (the first point), not by a list of points.
POSED = ('cube', 'text')


def marker_array(specs, stamp, frame_id=POSE_FRAME):
    """A ``MarkerArray``: ``DELETEALL``, then one marker per spec, stamped ``stamp``."""
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = frame_id
    clear.header.stamp = stamp
    out = MarkerArray(markers=[clear])
    for spec in specs:
        m = Marker(ns=spec.ns, id=int(spec.id), type=TYPES[spec.type], action=Marker.ADD,
                   text=spec.text)
        m.header.frame_id = frame_id
        m.header.stamp = stamp
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = (float(v) for v in spec.scale)
        m.color = ColorRGBA(r=float(spec.color[0]), g=float(spec.color[1]),
                            b=float(spec.color[2]), a=float(spec.color[3]))
        if spec.type in POSED:
            p = spec.points[0]
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in p)
        else:
            m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                        for p in spec.points]
        out.markers.append(m)
    return out
