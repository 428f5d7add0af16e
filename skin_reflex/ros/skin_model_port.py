"""
The map server's skin model: the calibrated URDF, its tile at a pose, and ``~/calibrate``.

The model's URDF comes from ``skin_model_file`` (by default ``<map_file>_skin.urdf``
beside the map file) when the server starts, or from ``~/calibrate``, which puts the
map's tiles onto ``robot_urdf`` (``core.calibration``), writes the result there
atomically and answers with the per-unit summary. The SkinModel is built for the map's
units and joints when first needed, and again when they change.
"""

import os
import threading

from skin_reflex.core.model_tile import choose_tile, SkinModel
from skin_reflex.core.robot_model import RobotModelError
from skin_reflex.core.smmap import EXPLORED, MapError
from skin_reflex.wire.atomic import write_text
from skin_reflex.wire.skin_urdf import SkinUrdfError


def beside_map(map_file):
    """Return where the skin model of a map file is kept: ``<map stem>_skin.urdf``."""
    return os.path.splitext(map_file)[0] + '_skin.urdf'


class SkinModelPort:
    """The skin model of a MapServer node: loaded, calibrated, and asked for tiles."""

    def __init__(self, node):
        self.node = node
        self.text = None            # the URDF of the robot with its calibrated skin
        self.model, self.key = None, None
        self.busy = threading.Lock()
        path = self.path()
        if os.path.exists(path):
            try:
                with open(path, encoding='utf-8') as f:
                    self.text = f.read()
                node.get_logger().info(f'skin model loaded from {path}')
            except OSError as err:
                node.get_logger().error(f'cannot read the skin model {path}: {err}')
        elif node.settings.tile_source != EXPLORED:
            node.get_logger().warn(
                f'tile_source {node.settings.tile_source} but no skin model at {path}: '
                'explored tiles only until ~/calibrate makes one')

    def path(self):
        return self.node.settings.skin_model_file or beside_map(self.node.map_file)

    def current(self):
        """Return the SkinModel of the map's units and joints, or None (said once)."""
        smmap = self.node.smmap
        if self.text is None or not len(smmap):
            return None
        key = (smmap.su_ids, smmap.dof_names)
        if key != self.key:
            self.key = key
            try:
                self.model = SkinModel(self.text, *key, self.node.joint_names)
                if self.model.missing:
                    self.node.get_logger().warn(
                        f'the skin model has no units {self.model.missing} of the map: '
                        'their rows of its tiles are zero')
            except (RobotModelError, SkinUrdfError) as err:
                self.model = None
                self.node.get_logger().error(f'skin model not used: {err}')
        return self.model

    def choose(self, positions):
        """Return (index, tile, distance, source) at a pose by tile_source, or None."""
        settings = self.node.settings
        model = None if settings.tile_source == EXPLORED else self.current()
        return choose_tile(self.node.smmap, model, positions, settings.tile_source,
                           settings.model_distance_rad)

    def on_calibrate(self, request, response):
        """~/calibrate: the skin onto robot_urdf from the map's tiles; answer with the summary."""
        # imported when first asked: it brings scipy.spatial, which every start of a server
        # that never calibrates would load for nothing
        from skin_reflex.core.calibration import calibrate_robot, CalibrationError, summary
        if not self.busy.acquire(blocking=False):
            response.success, response.message = False, 'already calibrating'
            return response
        node = self.node
        try:
            with node.state_lock:
                snapshot = node.smmap.copy()
            robot = node.settings.robot_urdf
            with open(robot, encoding='utf-8') as f:
                robot_text = f.read()
            mounts, text, ignored = calibrate_robot(robot_text, snapshot, node.joint_names,
                                                    robot)
            path = self.path()
            write_text(path, text)
            with node.state_lock:
                self.text, self.key = text, None
            kept = sum(m.status != 'excluded' for m in mounts)
            lines = [f'calibrated {kept} of {len(mounts)} units from {len(snapshot)} tiles; '
                     f'wrote {path}']
            if ignored:
                lines.append(f'{robot}: its su_ links (units {ignored}) ignored')
            response.success, response.message = True, '\n'.join(lines + summary(mounts))
            node.get_logger().info(lines[0])
        except (CalibrationError, MapError, OSError) as err:
            response.success, response.message = False, f'not calibrated: {err}'
            node.get_logger().error(response.message)
        finally:
            self.busy.release()
        return response
