"""
The model tile: a tile computed at any pose from the robot's URDF with its calibrated skin.

A URDF whose skin units are links ``su_<id>`` (``map calibrate``'s output) gives each
unit's Jacobian in its own frame at every pose (``RobotModel.unit_jacobians``). The
model tile holds these Jacobians and, from them, the lateral weights by the rule of w*
(``core.compare.ideal_lateral``, the rule the regression's tiles follow), method
``skin_model``. A unit of the map that the model does not have (left out by the
calibration) gets a row of zeros: it causes no motion.
"""

import math

import numpy as np

from skin_reflex.core.compare import ideal_lateral
from skin_reflex.core.robot_model import RobotModel
from skin_reflex.core.smmap import AUTO, EXPLORED, SKIN_MODEL, Tile
from skin_reflex.wire.skin_urdf import parse, unobservable_of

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
        self.silenced = {}        # su_id -> why its rows are zero (it contradicts the map)
        # the units whose mount the calibration could not fix whole (wire.skin_urdf)
        self.unobservable = sorted(u for u in unobservable_of(parse(urdf_text, source))
                                   if u in self.su_ids)

    def silence(self, reasons):
        """Give the units of {su_id: why} zero rows: no reflex from them."""
        self.silenced = dict(reasons)
        kept = [(i, u) for i, u in zip(self.rows, self.modelled) if u not in self.silenced]
        self.rows, self.modelled = [i for i, _ in kept], [u for _, u in kept]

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


# a unit of the model disagrees with the explored tiles when fewer than this share of its
# strong weights (|w| above STRONG_WEIGHT) have the explored sign, or its Jacobians are
# off the explored ones by more than MAX_JACOBIAN_ERROR (relative, over the tiles)
STRONG_WEIGHT = 0.1
MIN_SIGN_AGREEMENT = 0.5
MAX_JACOBIAN_ERROR = 0.5
# a model most of whose units disagree (every normal flipped, another robot) is refused
MAX_DISAGREEING_SHARE = 0.5


def disagreements(model, smmap):
    """
    Return {su_id: why} of the model's units that its tiles at the explored poses contradict.

    Per unit, over every explored tile: the share of its strong explored weights whose
    sign the model's tile has, and the relative error of the model's Jacobians against
    the explored ones (tiles with Jacobians only). A unit the model lacks is not judged.
    """
    units = list(model.su_ids)
    strong, agree = np.zeros(len(units)), np.zeros(len(units))
    error, norm = np.zeros(len(units)), np.zeros(len(units))
    for tile in smmap.tiles:
        ours = model.tile(tile.pose)
        big = np.abs(tile.lateral) > STRONG_WEIGHT
        strong += big.sum(axis=1)
        agree += (big & (np.sign(ours.lateral) == np.sign(tile.lateral))).sum(axis=1)
        if tile.jacobian is not None:
            error += ((ours.jacobian - tile.jacobian) ** 2).sum(axis=(1, 2))
            norm += (tile.jacobian ** 2).sum(axis=(1, 2))
    found = {}
    for k, u in enumerate(units):
        if u in model.missing:
            continue
        if strong[k] and agree[k] / strong[k] < MIN_SIGN_AGREEMENT:
            found[u] = (f'{int(agree[k])} of its {int(strong[k])} strong weights have the '
                        'sign of the explored tiles')
        elif norm[k] > 1e-12 and math.sqrt(error[k] / norm[k]) > MAX_JACOBIAN_ERROR:
            found[u] = (f'its Jacobians are {100.0 * math.sqrt(error[k] / norm[k]):.0f} % off '
                        'the explored tiles')
    return found


def check_model(su_ids, dof_names, joint_name_map=(), urdf_text=None, path=None):
    """
    Build the SkinModel of a text or a file (to run in a child: core.isolation).

    Return its units and its URDF as the model needs it: without comments and the white
    space between elements, so that the caller, which builds it again, never parses a
    hostile file's padding.
    """
    import xml.etree.ElementTree as ElementTree
    from skin_reflex.core.joint_names import JointNames
    from skin_reflex.wire.skin_urdf import parse, SkinUrdfError
    from skin_reflex.wire.untrusted import read_text
    if path is not None:
        urdf_text = read_text(path, 'the skin model', SkinUrdfError)
    model = SkinModel(urdf_text, su_ids, dof_names, JointNames(joint_name_map))
    root = parse(urdf_text)
    for element in root.iter():
        if element.text is not None and not element.text.strip():
            element.text = None
        if element.tail is not None and not element.tail.strip():
            element.tail = None
    return {'modelled': [int(u) for u in model.modelled],
            'missing': [int(u) for u in model.missing],
            'text': ElementTree.tostring(root, encoding='unicode')}
