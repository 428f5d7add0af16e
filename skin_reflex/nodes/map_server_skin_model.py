"""
The map server's skin model: the calibrated URDF, its tile at a pose, and ``~/calibrate``.

The model's URDF comes from ``skin_model_file`` (by default ``<map_file>_skin.urdf``
beside the map file) when the server starts, or from ``~/calibrate``, which puts the
map's tiles onto ``robot_urdf`` (``core.calibration``), writes the result there
atomically (never over the map file, the robot's URDF or anything but a regular file)
and answers with the per-unit summary.

Every file is untrusted (``wire.untrusted``, ``wire.skin_urdf.parse``), and what may
crash or block on one runs in a child process (``core.isolation``): the calibration, and
the first build of each model text. A thread of its own builds the model for the map's
units and joints (the selection never waits for it) and compares it with the explored
tiles (``core.model_tile.disagreements``): a unit that contradicts them gets no reflex
from the model, said in the log, on ``/diagnostics`` and in the tile info
(``silenced``); a model most of whose units do is refused. A second ``~/calibrate``
while one runs is answered at once; a node shutting down stops the child.
"""

import os
import threading
import traceback

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from skin_reflex.core.isolation import IsolationError, run_isolated
from skin_reflex.core.model_tile import (choose_tile, disagreements, MAX_DISAGREEING_SHARE,
                                         SkinModel)
from skin_reflex.core.robot_model import RobotModelError
from skin_reflex.core.smmap import EXPLORED, MapError, SKIN_MODEL
from skin_reflex.ros import messages
from skin_reflex.wire.atomic import write_text
from skin_reflex.wire.skin_urdf import beside_map, SkinUrdfError

MODEL_CHECK_TIMEOUT_S = 120.0     # the child's build of a model text
DIAGNOSTICS_PERIOD_S = 1.0
STATUS_NAME = 'skin model'


class MapServerSkinModel:
    """The skin model of a MapServer node: loaded, checked, calibrated, asked for tiles."""

    def __init__(self, node):
        self.node = node
        self.lock = threading.Lock()      # the text and the model, between the threads
        self.text = None            # the URDF of the robot with its calibrated skin (ours)
        self.text_from = None       # the file it is, or was written to
        self.generation = 0         # of the text: a model built of an older one is dropped
        self.model, self.key = None, None      # the model, and (units, joints, generation)
        self.problem = None         # why there is no model of the text (None: there is one)
        self.busy = threading.Lock()
        self.closing = False
        self.wake = threading.Event()
        self.status = DiagnosticStatus(level=DiagnosticStatus.OK,
                                       name=f'{node.get_name()}: {STATUS_NAME}',
                                       message='no skin model')
        self.diag_pub = node.create_publisher(DiagnosticArray, messages.DIAGNOSTICS, 10)
        self.diag_timer = node.create_timer(DIAGNOSTICS_PERIOD_S, self.publish_status)
        path = self.path()
        if os.path.lexists(path):
            # read (and checked) in a child by the first build: a path until then
            self.text_from = path
            node.get_logger().info(f'skin model: {path}')
        self.say_source()
        self.builder = threading.Thread(target=self.build_loop, daemon=True)
        self.builder.start()

    def path(self):
        return self.node.settings.skin_model_file or beside_map(self.node.settings.map_file)

    def say_source(self, source=None):
        """Say what tile_source (default: the setting) gives without a model."""
        source = source or self.node.settings.tile_source
        if source == EXPLORED or (self.text_from is not None and self.problem is None):
            return
        why = self.problem or f'no skin model at {self.path()}'
        if source == SKIN_MODEL:
            self.node.get_logger().warn(f'tile_source skin_model but {why}: no tile at all '
                                        'until ~/calibrate makes one (tile_source auto: the '
                                        'explored tiles meanwhile)')
        else:
            self.node.get_logger().warn(f'tile_source {source} but {why}: explored tiles '
                                        'only until ~/calibrate makes one')

    # --- the model, built beside the selection ------------------------------------------

    def current(self):
        """Return the SkinModel of the map's units and joints, or None (one is asked for)."""
        smmap = self.node.smmap
        if (self.text is None and self.text_from is None) or not len(smmap):
            return None
        key = (smmap.su_ids, smmap.dof_names, self.generation)
        if key != self.key:
            self.wake.set()
            return None
        return self.model

    def build_loop(self):
        """Build the model the selection asks for, until the node closes."""
        while not self.closing:
            self.wake.wait(0.5)
            self.wake.clear()
            if self.closing:
                return
            try:
                self.build()
            except Exception:  # noqa: B902  a model that cannot be built is no model
                self.node.get_logger().error(f'skin model not built:\n{traceback.format_exc()}')

    def build(self):
        """Build and check the model of the current text for the map's units and joints."""
        node = self.node
        with node.state_lock:
            smmap = node.smmap.copy()
            text, path, generation = self.text, self.text_from, self.generation
        key = (smmap.su_ids, smmap.dof_names, generation)
        if (text is None and path is None) or not len(smmap) or key == self.key:
            return
        names = node.joint_names
        model, problem = None, None
        try:
            # first in a child: the kinematics library may crash on a hostile file, which
            # only the child reads; it answers the URDF without what the model needs not
            checked = run_isolated('skin_reflex.core.model_tile:check_model', {
                'su_ids': list(smmap.su_ids), 'dof_names': list(smmap.dof_names),
                'joint_name_map': names.entries(), 'urdf_text': text,
                'path': None if text is not None else path},
                MODEL_CHECK_TIMEOUT_S, 'the skin model', cancelled=lambda: self.closing,
                errors=(RobotModelError, SkinUrdfError))
            model = SkinModel(checked['text'], smmap.su_ids, smmap.dof_names, names)
            if model.missing:
                node.get_logger().warn(f'the skin model has no units {model.missing} of the '
                                       'map: their rows of its tiles are zero')
            found = disagreements(model, smmap)
            if len(found) > MAX_DISAGREEING_SHARE * max(len(model.modelled), 1):
                problem = (f'{len(found)} of its {len(model.modelled)} units contradict the '
                           f'explored tiles (unit {next(iter(found))}: '
                           f'{found[next(iter(found))]}): a wrong or flipped model')
                model = None
            elif found:
                model.silence(found)
                node.get_logger().warn(
                    f'the skin model contradicts the explored tiles at units {sorted(found)}: '
                    'no reflex from them under the model (' + '; '.join(
                        f'{u}: {why}' for u, why in sorted(found.items())) + ')')
        except (IsolationError, RobotModelError, SkinUrdfError) as err:
            problem, model = str(err), None
        if problem is not None:
            node.get_logger().error(f'skin model not used: {problem}')
        with self.lock:
            if generation != self.generation:
                return       # a new text came meanwhile: its own build follows
            self.model, self.key, self.problem = model, key, problem
        self.set_status(model, problem)
        if problem is not None:
            self.say_source()

    def set_status(self, model, problem):
        """Keep the /diagnostics status of the model (published every second)."""
        if problem is not None:
            level, message, values = DiagnosticStatus.ERROR, f'not used: {problem}', []
        elif model.silenced:
            level = DiagnosticStatus.WARN
            message = f'units {sorted(model.silenced)} contradict the explored tiles: no reflex'
            values = [KeyValue(key=f'su_{u}', value=why) for u, why in
                      sorted(model.silenced.items())]
        else:
            level, message, values = (DiagnosticStatus.OK,
                                      f'{len(model.modelled)} units agree with the map', [])
        self.status = DiagnosticStatus(level=level, name=self.status.name, message=message,
                                       values=values)
        self.publish_status()

    def publish_status(self):
        if self.text_from is None:
            return          # no skin model, and none was asked for: nothing to say
        msg = DiagnosticArray(status=[self.status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    def info(self):
        """Return what the tile info says of the model: the units it silenced, and unseen."""
        model, info = self.model, {}
        if model is not None and model.silenced:
            info['silenced'] = sorted(model.silenced)
        if model is not None and model.unobservable:
            # their place in the picture is one guess of many: RViz shows them apart
            info['unobservable'] = list(model.unobservable)
        return info

    def choose(self, positions):
        """Return (index, tile, distance, source) at a pose by tile_source, or None."""
        settings = self.node.settings
        model = None if settings.tile_source == EXPLORED else self.current()
        return choose_tile(self.node.smmap, model, positions, settings.tile_source,
                           settings.model_distance_rad)

    # --- ~/calibrate ---------------------------------------------------------------------

    def on_calibrate(self, request, response):
        """~/calibrate: the skin onto robot_urdf from the map's tiles; answer with the summary."""
        if not self.busy.acquire(blocking=False):
            response.success, response.message = False, 'busy: a calibration is running'
            return response
        try:
            return self.calibrate(response)
        finally:
            self.busy.release()

    def calibrate(self, response):
        """Calibrate (the busy lock held); fill in and return the response."""
        # imported when first asked, after the busy check (a second call is not kept waiting
        # on the first's import): a server that never calibrates never loads it
        from skin_reflex.core.calibration import calibrate_isolated, CalibrationError, summary
        node = self.node
        try:
            with node.state_lock:
                snapshot = node.smmap.copy()
            robot = node.settings.robot_urdf
            mounts, text, ignored = calibrate_isolated(
                robot, snapshot, node.joint_names.entries(), 'robot_urdf',
                cancelled=lambda: self.closing)
            path = self.path()
            write_text(path, text, keep=((node.settings.map_file, 'the map file (map_file)'),
                                         (robot, 'the robot URDF (robot_urdf)')))
            with self.lock:
                self.text, self.text_from, self.problem = text, path, None
                self.generation += 1
            self.wake.set()
            kept = sum(m.status != 'excluded' for m in mounts)
            lines = [f'calibrated {kept} of {len(mounts)} units from {len(snapshot)} tiles; '
                     f'wrote {path}']
            if ignored:
                lines.append(f'{robot}: its su_ links (units {ignored}) ignored')
            response.success, response.message = True, '\n'.join(lines + summary(mounts))
            node.get_logger().info(lines[0])
        except (CalibrationError, IsolationError, MapError, OSError) as err:
            response.success, response.message = False, f'not calibrated: {err}'
            node.get_logger().error(response.message)
        return response

    def close(self):
        """Stop the builder and any child at work (a calibration answers 'stopped')."""
        self.closing = True
        self.wake.set()
        self.builder.join(timeout=1.0)
