"""
The model tile: a tile computed at any pose from the robot's URDF with its calibrated skin.

A URDF whose skin units are links ``su_<id>`` (``map calibrate``'s output) gives each
unit's Jacobian in its own frame at every pose (``RobotModel.unit_jacobians``). The
model tile holds these Jacobians and, from them, the lateral weights by the rule of w*
(``core.compare.ideal_lateral``, the rule the regression's tiles follow), method
``skin_model``. A unit of the map that the model does not have (left out by the
calibration) gets a row of zeros: it causes no motion.
"""

import numpy as np

from skin_reflex.core.compare import ideal_lateral
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.core.smmap import AUTO, EXPLORED, SKIN_MODEL, Tile

METHOD = SKIN_MODEL


class SkinModel:
    """A robot with its skin, posed on demand to give the tile of a pose."""

    def __init__(self, urdf_text, su_ids, dof_names, joint_names=None, source='the model'):
        """
        Model a skin URDF for the map's units and joints (RobotModelError if it cannot).

        ``joint_names``: a JointNames (joint_name_map), the map's joint names to the URDF's.
        """
        self.model = RobotModel(urdf_text, source)
        self.su_ids = tuple(su_ids)
        self.dof_names = tuple(dof_names)
        self.robot_names = [joint_names.to_robot(n) if joint_names else n for n in dof_names]
        self.model.columns(self.robot_names)          # every joint known, or RobotModelError
        self.rows = [i for i, u in enumerate(self.su_ids) if u in self.model.unit_frames]
        self.modelled = [self.su_ids[i] for i in self.rows]
        self.missing = [u for u in self.su_ids if u not in self.model.unit_frames]

    def tile(self, pose):
        """Return the model's Tile at a pose (the map's joints, dof_names order, rad)."""
        pose = np.asarray(pose, dtype=np.float64)
        self.model.set_pose(dict(zip(self.robot_names, pose)))
        n = len(self.dof_names)
        jacobian = np.zeros((len(self.su_ids), 3, n))
        if self.rows:
            jacobian[self.rows] = self.model.unit_jacobians(self.robot_names, self.modelled)
        lateral = np.array([ideal_lateral(c) for c in jacobian]).reshape(len(self.su_ids), n)
        return Tile(self.su_ids, self.dof_names, pose, lateral, method=METHOD,
                    jacobian=jacobian)


def choose_tile(smmap, model, positions, tile_source, model_distance_rad):
    """
    Return (index, tile, distance, source) for a pose, or None when there is no tile.

    ``explored``: the nearest tile of the map, as the paper (index, its distance);
    ``skin_model``: the model's tile at the pose (index -1, distance 0); ``auto``: the
    nearest explored tile within ``model_distance_rad``, else the model's. ``model``:
    a SkinModel of the map's units and joints, or None (then only explored tiles).
    ``positions``: {map joint name: rad}; MapError when a map joint is not among them.
    """
    nearest = smmap.nearest(positions) if len(smmap) else None
    if model is not None and (tile_source == SKIN_MODEL or (
            tile_source == AUTO and (nearest is None or nearest[2] > model_distance_rad))):
        return -1, model.tile(smmap.pose_vector(positions)), 0.0, SKIN_MODEL
    if tile_source == SKIN_MODEL or nearest is None:
        return None
    return (*nearest, EXPLORED)
