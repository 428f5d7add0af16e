"""
The skin in RViz: each unit's normal as an arrow in its own frame, coloured by its reaction.

``/skin_reflex/markers`` (visualization_msgs/MarkerArray): one arrow a unit, in the frame
``su_<id>`` (the URDF's link, which robot_state_publisher gives RViz), along the unit's
z (its normal), longer the stronger its reaction rho_i, red while touched. The timer runs
only while the topic has a reader (a publisher's ``matched`` event starts and stops it),
on the steady clock: every executor wake-up holds the GIL the mixer's 1 kHz loop needs,
and a cancelled timer on sim time still woke the executor at every /clock message.
RViz keeps a marker until it is replaced, so a reader gets each marker once and then only
those that change; those it has not had yet (a new reader, a new unit list) go
``MARKER_CHUNK`` a tick: rclpy converts a MarkerArray in one C call that holds the GIL,
and a whole skin's at once stalled the reaction loop.
"""

import math

from geometry_msgs.msg import Point, Quaternion
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from skin_reflex.ros import messages
from visualization_msgs.msg import Marker, MarkerArray

MARKER_PERIOD_S = 0.2    # markers are looked at this often, while someone reads them
MARKER_CHUNK = 100       # markers not sent yet go this many a tick


def unit_marker(unit):
    """Return the RViz arrow of a unit: along its normal, in its own frame su_<id>."""
    marker = Marker(ns='skin_units', id=int(unit), type=Marker.ARROW, action=Marker.ADD)
    marker.header.frame_id = f'su_{unit}'
    # an arrow points along its pose's x: turn x onto the unit's z (its normal)
    marker.pose.orientation = Quaternion(x=0.0, y=-math.sqrt(0.5), z=0.0, w=math.sqrt(0.5))
    marker.pose.position = Point()
    marker.scale.y = marker.scale.z = 0.006
    marker.color.a, marker.color.g = 1.0, 0.2
    return marker


# a unit's colour (r, g, b): touched; its mount partly unseen by the calibration (its
# place in the picture is one guess of many); otherwise
TOUCHED, UNOBSERVABLE, AT_REST = (1.0, 0.2, 0.1), (1.0, 0.7, 0.0), (0.1, 0.2, 0.9)


class SkinMarkers:
    """The markers of a mixer's units, published while someone reads them."""

    def __init__(self, node, lock, mixer):
        """``mixer``: the ``core.mixer.Mixer`` whose reactions are shown, read under lock."""
        self.node, self.lock, self.mixer = node, lock, mixer
        self.cache = None
        self.publisher = node.create_publisher(
            MarkerArray, messages.MARKERS, 10,
            event_callbacks=PublisherEventCallbacks(matched=self.on_readers))
        self.timer = node.create_timer(MARKER_PERIOD_S, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.timer.cancel()

    def on_readers(self, info):
        """Run the timer while the markers have readers (RViz came or went)."""
        if info.current_count == 0:
            self.timer.cancel()
            return
        if info.current_count_change > 0 and self.cache is not None:
            self.cache['unsent'][:] = True   # a new reader: every marker again
        if self.timer.is_canceled():
            self.timer.reset()

    def publish(self):
        """Publish the markers of the units whose reaction changed, and of those not sent yet."""
        with self.lock:
            mixer = self.mixer
            if mixer.su_ids is None:
                return
            su_ids = list(mixer.su_ids)
            n = len(su_ids)
            # a unit list that just changed has no reactions yet
            rho_i = (np.abs(mixer.unit_reaction) if mixer.unit_reaction is not None
                     and mixer.unit_reaction.shape == (n,) else np.zeros(n))
            touched = mixer.rho.get('proximity', np.zeros(n)) > 0
            if touched.shape != (n,):
                touched = np.zeros(n, dtype=bool)
            info = mixer.tile_info or {}
            unseen = set(info.get('unobservable') or ())
        unobservable = np.array([u in unseen for u in su_ids], dtype=bool)
        length = np.round(0.03 + 0.1 * np.minimum(rho_i, 1.0), 3)
        cache = self.cache
        if cache is None or cache['su_ids'] != su_ids:
            cache = self.cache = {'su_ids': su_ids, 'markers': [
                unit_marker(unit) for unit in su_ids], 'unsent': np.ones(n, dtype=bool)}
            changed = np.zeros(n, dtype=bool)
        else:
            changed = ((length != cache['length']) | (touched != cache['touched'])
                       | (unobservable != cache['unobservable']))
        cache['length'], cache['touched'], cache['unobservable'] = length, touched, unobservable
        unsent = np.flatnonzero(cache['unsent'] & ~changed)[:MARKER_CHUNK]
        changed[unsent] = True
        cache['unsent'] &= ~changed
        changed = np.flatnonzero(changed)
        if changed.size == 0:
            return
        stamp = self.node.get_clock().now().to_msg()
        markers = []
        for k in changed.tolist():
            marker = cache['markers'][k]
            marker.header.stamp = stamp
            marker.scale.x = float(length[k])
            marker.color.r, marker.color.g, marker.color.b = (
                TOUCHED if touched[k] else UNOBSERVABLE if unobservable[k] else AT_REST)
            markers.append(marker)
        self.publisher.publish(MarkerArray(markers=markers))
