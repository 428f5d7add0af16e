"""
Where each skin unit sits on the robot: its mount, from the map's tiles and the robot's model.

A tile holds, per unit, the Jacobian C (3 x n, m/rad) the regression measured in the
unit's own frame at the tile's pose, and the gravity g the unit's accelerometer read
there at rest. A unit fixed on a body of the robot at t (m) and R (its frame's
rotation) in the body's frame moves at ``R C = A + B x t`` (column by column), where A
and B are the body frame origin's linear and angular Jacobian in the body frame
(``RobotModel.body_jacobians``), and reads ``R g/|g| = R_world_body^T z``. Per unit and
per candidate body, over all tiles:

1. a closed-form first guess: both relations are linear in (M = R, t); least squares,
   then M projected onto the rotations (SVD);
2. Gauss-Newton with Levenberg's damping on (a turn of R, t, the unit's gain), the
   analytic Jacobian; the gain scales the measured C (a sensitivity or a bias of the
   regression), within ``MAX_GAIN_ERROR`` of 1 and held near 1 by a prior;
3. should the fit still be poor, again from 24 starting orientations (the cube's).

The body whose fit leaves the smallest relative residual (``sqrt(sum |r|^2 / sum
|C|^2)``, gravity rows counted at the unit's own scale) is the unit's; on a tie the one
nearer the base. A unit no joint moves stays on the base: gravity gives its orientation
(up to a turn about the vertical), nothing its position (a warning says so). A unit no
body fits (residual above ``MAX_RESIDUAL``) is left out of the model.

What the data cannot see is named, not guessed: the null space of the fit's Jacobian
on noise-free data at the mount, split into turns (with the shift that comes with them)
and pure shifts, each in the parent link's frame; e.g. a unit on the first link of an
arm whose first axis is vertical can turn about that axis, and shift along it, without
changing any reading.
"""

from dataclasses import asdict, dataclass, field
import itertools

import numpy as np

from skin_reflex.core.robot_model import REST_READING_M_S2, rotation_of_rpy, rpy_of, turn

MAX_RESIDUAL = 0.25          # a unit whose best fit leaves more is left out
RESTART_RESIDUAL = 0.08      # a fit leaving more is tried again from the 24 orientations
TIE = 1.05                   # bodies within this factor of the best fit count as a tie
STILL_M_RAD = 0.005          # a unit whose columns are this small (RMS) no joint moves
SHIFT_SCALE_M = 0.1          # a shift of this much weighs as a turn of 1 rad in the null space
NULL_TOLERANCE = 1e-6        # relative singular value below which a direction is unseen
ITERATIONS = 40
GRAVITY_MIN_M_S2 = 1.0       # a rest reading weaker than this tells no direction
GAIN_PRIOR = 0.2             # a gain off 1 by x costs as much as residuals of 0.2 x
MAX_GAIN_ERROR = 0.1         # and it stays within 10 % of 1


class CalibrationError(ValueError):
    """A map or a robot the calibration cannot use; the message says what is missing."""


@dataclass
class Mount:
    """One unit's estimated mount, as ``map calibrate --json`` prints it."""

    su_id: int
    status: str              # 'fitted', 'base' (no joint moves it) or 'excluded'
    link: str = None         # the parent link
    body: int = None         # the parent body (Pinocchio's joint id, 0 the base)
    xyz: list = None         # m, in the parent link's frame
    rpy: list = None         # rad, the unit's frame in the parent link's frame
    residual: float = None   # relative, of the best fit
    gravity_error_deg: float = None
    gain: float = None       # the scale of its measured Jacobians against the model's
    unobservable: list = field(default_factory=list)
    note: str = ''

    @property
    def rotation(self):
        """Return the unit frame's rotation in the parent link's frame (3 x 3)."""
        return rotation_of_rpy(self.rpy)

    def as_dict(self):
        return asdict(self)


def skew(v):
    """Return the cross-product matrices of 3-vectors (..., 3): a cross b as a matrix product."""
    v = np.asarray(v, dtype=np.float64)
    m = np.zeros(v.shape + (3,))
    m[..., 0, 1], m[..., 0, 2] = -v[..., 2], v[..., 1]
    m[..., 1, 0], m[..., 1, 2] = v[..., 2], -v[..., 0]
    m[..., 2, 0], m[..., 2, 1] = -v[..., 1], v[..., 0]
    return m


def nearest_rotation(m):
    """Return the rotation nearest to a 3 x 3 matrix (Frobenius), det +1."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


def turn_onto(a, b):
    """Return the smallest rotation R with R a = b (unit vectors)."""
    axis = np.cross(a, b)
    sine, cosine = np.linalg.norm(axis), float(np.dot(a, b))
    if sine < 1e-12:
        if cosine > 0:
            return np.eye(3)
        other = np.eye(3)[np.argmin(np.abs(a))]
        axis = np.cross(a, other)
        return turn(np.pi * axis / np.linalg.norm(axis))
    return turn(axis / sine * np.arctan2(sine, cosine))


def cube_rotations():
    """Return the 24 rotations of the cube, the multi-start's orientations."""
    found = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            for row, (col, sign) in enumerate(zip(perm, signs)):
                m[row, col] = sign
            if np.linalg.det(m) > 0:
                found.append(m)
    return found


@dataclass
class UnitData:
    """One unit's measurements over the tiles, and the model's bodies at the tiles' poses."""

    columns: np.ndarray      # (k, 3, n) measured Jacobians, unit frame
    gravity: np.ndarray      # (k, 3) unit directions of the rest readings (rows of zeros: none)
    scale: float             # RMS column norm, m/rad


class Fit:
    """The fit of one unit to one body over k poses (the body's A, B and up-vectors)."""

    def __init__(self, data, a, b, up):
        self.data = data
        self.a = a.transpose(0, 2, 1).reshape(-1, 3)      # (k n, 3)
        self.b = b.transpose(0, 2, 1).reshape(-1, 3)
        self.c = data.columns.transpose(0, 2, 1).reshape(-1, 3)
        has = np.linalg.norm(data.gravity, axis=1) > 0.5
        self.g = data.gravity[has]
        self.up = up[has]
        self.w = max(data.scale, STILL_M_RAD)              # gravity rows at the unit's scale
        self.skew_b = skew(self.b)
        self.norm = np.sqrt(np.sum(self.c ** 2) + self.w ** 2 * len(self.g))
        # the unit's gain (its Jacobians' scale: an accelerometer's sensitivity, the
        # regression's bias) is fitted too, held near 1 where the data cannot tell it
        self.prior = GAIN_PRIOR * np.sqrt(np.sum(self.c ** 2))

    def residual_vector(self, rotation, t, gain=1.0, c=None, g=None):
        c = self.c if c is None else c
        g = self.g if g is None else g
        rows = gain * c @ rotation.T - self.a + self.b @ skew(t).T      # b x t = -(t x b)
        grav = self.w * (g @ rotation.T - self.up)
        return np.concatenate([rows.ravel(), grav.ravel(), [self.prior * (gain - 1.0)]])

    def jacobian(self, rotation, gain=1.0, c=None, g=None):
        """Return the residual's derivative by (a turn of R on the left, t, gain): rows x 7."""
        c = self.c if c is None else c
        g = self.g if g is None else g
        rc = c @ rotation.T
        rg = g @ rotation.T
        jc = np.zeros((len(c), 3, 7))
        jc[:, :, :3] = -gain * skew(rc)
        jc[:, :, 3:6] = -self.skew_b        # d(-b x t)/dt
        jc[:, :, 6] = rc
        jg = np.zeros((len(g), 3, 7))
        jg[:, :, :3] = -self.w * skew(rg)
        prior = np.zeros((1, 7))
        prior[0, 6] = self.prior
        return np.concatenate([jc.reshape(-1, 7), jg.reshape(-1, 7), prior])

    def first_guess(self):
        """Least squares of M c - b x t = a, M g = up in (M, t); M projected onto rotations."""
        # row i of M c - skew(b) t = a: c in the columns of M's row i, -skew(b)[i] at t's
        n, k = len(self.c), len(self.g)
        rows = np.zeros((3 * (n + k), 12))
        for i in range(3):
            rows[i:3 * n:3, 3 * i:3 * i + 3] = self.c
            rows[i:3 * n:3, 9:] = -self.skew_b[:, i]
            rows[3 * n + i::3, 3 * i:3 * i + 3] = self.w * self.g
        rhs = np.concatenate([self.a.ravel(), self.w * self.up.ravel()])
        x = np.linalg.lstsq(rows, rhs, rcond=None)[0]
        return nearest_rotation(x[:9].reshape(3, 3)), x[9:]

    def refine(self, rotation, t):
        """Gauss-Newton with Levenberg's damping from (rotation, t); return (R, t, relative)."""
        gain = 1.0
        cost = np.sum(self.residual_vector(rotation, t) ** 2)
        damping = 1e-3
        for _ in range(ITERATIONS):
            r = self.residual_vector(rotation, t, gain)
            j = self.jacobian(rotation, gain)
            jtj, jtr = j.T @ j, j.T @ r
            step = -np.linalg.solve(jtj + damping * (np.diag(np.diag(jtj)) + 1e-9 * np.eye(7)),
                                    jtr)
            new_rotation = turn(step[:3]) @ rotation
            new_t = t + step[3:6]
            new_gain = float(np.clip(gain + step[6], 1.0 - MAX_GAIN_ERROR, 1.0 + MAX_GAIN_ERROR))
            new_cost = np.sum(self.residual_vector(new_rotation, new_t, new_gain) ** 2)
            if new_cost < cost:
                converged = cost - new_cost < 1e-9 * cost + 1e-24
                rotation, t, gain, cost = new_rotation, new_t, new_gain, new_cost
                damping = max(damping / 10.0, 1e-9)
                if converged or np.linalg.norm(step) < 1e-10:
                    break
            else:
                damping *= 10.0
                if damping > 1e8:
                    break
        return rotation, t, float(np.sqrt(cost) / self.norm), gain

    def solve(self, restart=False):
        """Return (R, t, relative residual): the first guess refined, or the best of 24 starts."""
        guess = self.first_guess()
        best = self.refine(*guess)
        if restart:
            for start in cube_rotations():
                found = self.refine(start, guess[1])
                if found[2] < best[2]:
                    best = found
        self.gain = best[3]
        return best[:3]

    def unobservable(self, rotation, t):
        """Return the null space (6 x k) of the fit at (R, t) on the model's own readings."""
        c = (self.a + np.cross(self.b, t)) @ rotation     # R^T (a + b x t), row-wise
        g = self.up @ rotation
        # (the gain's own column left out: where the data cannot tell it, the prior does)
        j = self.jacobian(rotation, 1.0, c, g)[:-1, :6]
        j[:, 3:] *= SHIFT_SCALE_M
        _, s, vt = np.linalg.svd(j)       # vt: 6 x 6
        s = np.concatenate([s, np.zeros(6 - s.size)])
        if s[0] == 0.0:
            return np.eye(6)
        null = vt[s < NULL_TOLERANCE * s[0]].T
        null[3:] *= SHIFT_SCALE_M
        return null


def describe_null(null, link):
    """Name a null space (6 x k: a turn, a shift) as turns and shifts in a link's frame."""
    if null.shape[1] == 0:
        return []
    words = []
    rot = null[:3]
    u, s, vt = np.linalg.svd(rot)
    rank = int(np.sum(s > 1e-6 * max(1.0, s[0] if s.size else 1.0)))
    turns = null @ vt[:rank].T if rank else np.zeros((6, 0))
    shifts = null @ vt[rank:].T
    for v in turns.T:
        axis = v[:3] / np.linalg.norm(v[:3])
        words.append(f'a turn about {_vector(axis)} of {link}')
    for v in shifts.T:
        direction = v[3:] / np.linalg.norm(v[3:])
        words.append(f'a shift along {_vector(direction)} of {link}')
    return words


def _vector(v):
    if v[np.argmax(np.abs(v))] < 0:
        v = -v
    v = np.where(np.abs(v) < 5e-4, 0.0, v) + 0.0     # no '-0.000'
    return '[' + ' '.join(f'{x:.3f}' for x in v) + ']'


def check_tiles(tiles):
    """Raise CalibrationError unless every tile has Jacobians and gravity of one unit list."""
    if not tiles:
        raise CalibrationError('the map has no tiles: explore a pose first')
    lacking = [(i, w) for i, tile in enumerate(tiles)
               for w, value in (('jacobian', tile.jacobian), ('gravity', tile.gravity))
               if value is None]
    if lacking:
        what = sorted({w for _, w in lacking})
        raise CalibrationError(
            f'tiles {sorted({i for i, _ in lacking})} of the map have no '
            f'{" and no ".join(what)}: the calibration needs both in every tile; explore '
            "again with this version's pose_explorer (map version 3: every tile stores the "
            "regression's Jacobians and the gravity at rest)")


def unit_data(tiles, row):
    """Return one unit's UnitData over the tiles (its row in each)."""
    columns = np.array([tile.jacobian[row] for tile in tiles])
    gravity = np.array([tile.gravity[row] for tile in tiles])
    norms = np.linalg.norm(gravity, axis=1, keepdims=True)
    directions = np.where(norms > GRAVITY_MIN_M_S2, gravity / np.maximum(norms, 1e-12), 0.0)
    scale = float(np.sqrt(np.mean(np.sum(columns ** 2, axis=1))))
    return UnitData(columns, directions, scale)


def body_poses(model, tiles, dof_names):
    """Return {body: (A k x 3 x n, B, up k x 3)}: the model's bodies at the tiles' poses."""
    per_body = {}
    up_world = REST_READING_M_S2 / np.linalg.norm(REST_READING_M_S2)
    for tile in tiles:
        model.set_pose(dict(zip(dof_names, tile.pose)))
        for body, (a, b, rotation) in model.body_jacobians(dof_names).items():
            per_body.setdefault(body, ([], [], []))
            per_body[body][0].append(a)
            per_body[body][1].append(b)
            per_body[body][2].append(rotation.T @ up_world)
    return {body: tuple(np.array(x) for x in v) for body, v in per_body.items()}


def depth(model, body):
    return len(model.moved_by(body))


def calibrate_unit(model, su_id, data, bodies):
    """Return the Mount of one unit, from its data and the bodies at the tiles' poses."""
    up = bodies[0][2]
    if data.scale < STILL_M_RAD:
        return base_mount(model, su_id, data, up)
    candidates = [(body, Fit(data, a, b, body_up))
                  for body, (a, b, body_up) in bodies.items() if body != 0]
    fits = [(*fit.solve()[::-1], body, fit) for body, fit in candidates]
    if min(f[0] for f in fits) > RESTART_RESIDUAL:      # no body fits well: a local minimum?
        fits = [(*fit.solve(restart=True)[::-1], body, fit) for body, fit in candidates]
    fits = [(residual, body, rotation, t, fit) for residual, t, rotation, body, fit in fits]
    best = min(f[0] for f in fits)
    tied = [f for f in fits if f[0] <= TIE * best + 1e-9]
    residual, body, rotation, t, fit = min(tied, key=lambda f: depth(model, f[1]))
    link = model.link_of(body)
    if residual > MAX_RESIDUAL:
        return Mount(su_id, 'excluded', link, body, residual=residual,
                     note=f'no link fits it: the best, {link}, leaves a residual of '
                          f'{residual:.2f} (more than {MAX_RESIDUAL}); left out of the model')
    return Mount(su_id, 'fitted', link, body, t.tolist(),
                 rpy_of(rotation).tolist(), residual,
                 gravity_error_deg(rotation, fit), fit.gain,
                 describe_null(fit.unobservable(rotation, t), link))


def gravity_error_deg(rotation, fit):
    if len(fit.g) == 0:
        return None
    cosines = np.clip(np.sum((fit.g @ rotation.T) * fit.up, axis=1), -1.0, 1.0)
    return float(np.degrees(np.max(np.arccos(cosines))))


def base_mount(model, su_id, data, up):
    """Return the mount of a unit no joint moves: on the base, its rest reading up."""
    link = model.link_of(0)
    has = np.linalg.norm(data.gravity, axis=1) > 0.5
    if not np.any(has):
        return Mount(su_id, 'excluded', link, 0, note='no joint moves it and it read no '
                     'gravity: nothing tells where it is; left out of the model')
    g = data.gravity[has].mean(axis=0)
    g /= np.linalg.norm(g)
    rotation = turn_onto(g, up[0])
    return Mount(su_id, 'base', link, 0, [0.0, 0.0, 0.0],
                 rpy_of(rotation).tolist(), 0.0,
                 float(np.degrees(np.arccos(np.clip(up[0] @ rotation @ g, -1.0, 1.0)))),
                 unobservable=[f'a turn about [0.000 0.000 1.000] of {link}',
                               f'its position on {link}'],
                 note=f'no joint moves it: put on {link} with its normal from gravity; '
                      'its position and its turn about the vertical are unknown')


def calibrate(model, tiles, dof_names=None):
    """
    Return [Mount] per unit of the tiles (in su_ids order) on a RobotModel.

    ``dof_names``: the robot's names of the tiles' columns (a joint_name_map applied),
    by default the tiles' own. CalibrationError for tiles without Jacobians or gravity,
    of different unit lists, or joints the robot does not have.
    """
    check_tiles(tiles)
    su_ids, names = tiles[0].su_ids, tiles[0].dof_names
    tiles = [tile if (tile.su_ids, tile.dof_names) == (su_ids, names)
             else tile.reordered(su_ids, names) for tile in tiles]
    dof_names = tuple(names if dof_names is None else dof_names)
    missing = [n for n in dof_names if n not in model.joint_names]
    if missing:
        raise CalibrationError(
            f"the map's joints {list(dof_names)} are not those of the robot's URDF "
            f'{model.joint_names} (it has no {missing}): give the URDF of the robot the map '
            "was explored on (the map server's robot_urdf, map calibrate's --robot), or, "
            'where only the names differ, joint_name_map entries MAP=ROBOT')
    bodies = body_poses(model, tiles, dof_names)
    return [calibrate_unit(model, su_id, unit_data(tiles, row), bodies)
            for row, su_id in enumerate(su_ids)]


def mounts_for_urdf(mounts):
    """Return [(su_id, parent link, xyz, rpy, what the data cannot see)] of the units kept."""
    return [(m.su_id, m.link, m.xyz, m.rpy, list(m.unobservable)) for m in mounts
            if m.status != 'excluded']


def calibrate_robot(robot_text, smmap, joint_names=None, source='the robot'):
    """
    Return (mounts, the robot's URDF with its calibrated skin, ids of su_ links ignored).

    ``robot_text``: the robot's URDF; any ``su_`` links it has are left out first.
    ``joint_names``: a JointNames (joint_name_map) from the map's joints to the robot's.
    """
    from skin_reflex.core.robot_model import RobotModel, RobotModelError
    from skin_reflex.wire.skin_urdf import SkinUrdfError, strip_skin, with_skin
    try:
        bare, ignored = strip_skin(robot_text, source)
        model = RobotModel(bare, source)
    except (SkinUrdfError, RobotModelError) as err:
        raise CalibrationError(str(err)) from None
    tiles = list(smmap.tiles)
    dof_names = None
    if tiles:
        names = tiles[0].dof_names
        dof_names = [joint_names.to_robot(n) for n in names] if joint_names else list(names)
    mounts = calibrate(model, tiles, dof_names)
    return mounts, with_skin(bare, mounts_for_urdf(mounts), source), ignored


# the calibration of a hostile robot URDF may crash the kinematics library or take long:
# the nodes and the CLI run it in a child process (core.isolation) within these
CALIBRATION_TIMEOUT_S = 600.0


def calibrate_file(robot_path, map_data, joint_name_map=(), what='robot URDF'):
    """
    calibrate_robot of a robot URDF file and a map's data, as JSON-able values.

    The file is read here (``wire.untrusted``: a regular file, bounded), in the child
    process: the caller never holds a hostile file's megabytes.
    """
    from skin_reflex.core.joint_names import JointNames
    from skin_reflex.core.smmap import SensoryMotorMap
    from skin_reflex.wire.untrusted import read_text
    robot_text = read_text(robot_path, what, CalibrationError)
    mounts, text, ignored = calibrate_robot(robot_text, SensoryMotorMap.from_dict(map_data),
                                            JointNames(joint_name_map), robot_path)
    return {'mounts': [json_ready(m.as_dict()) for m in mounts], 'text': text,
            'ignored': [int(u) for u in ignored]}


def json_ready(value):
    """Return a value with numpy's numbers and arrays as Python's."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def calibrate_isolated(robot_path, smmap, joint_name_map=(), what='robot URDF',
                       cancelled=None):
    """
    Return calibrate_robot's (mounts, URDF, ignored) of a robot URDF file, in a child.

    CalibrationError and MapError as calibrate_robot raises them (and for a file that
    cannot be read, named ``what``); IsolationError when the child crashed, ran out of
    memory or time, or ``cancelled()`` stopped it.
    """
    from skin_reflex.core.isolation import run_isolated
    from skin_reflex.core.smmap import MapError
    answer = run_isolated('skin_reflex.core.calibration:calibrate_file', {
        'robot_path': robot_path, 'map_data': smmap.to_dict(),
        'joint_name_map': list(joint_name_map), 'what': what}, CALIBRATION_TIMEOUT_S,
        f'calibrating onto {robot_path}', cancelled=cancelled,
        errors=(CalibrationError, MapError))
    return [Mount(**m) for m in answer['mounts']], answer['text'], answer['ignored']


def summary(mounts):
    """Return the per-unit lines of a calibration, as the CLI and ~/calibrate say them."""
    lines = []
    for m in mounts:
        if m.status == 'excluded':
            lines.append(f'su_{m.su_id}: left out: {m.note}')
            continue
        where = (f'on {m.link} at [{" ".join(f"{x:.4f}" for x in m.xyz)}] m, rpy '
                 f'[{" ".join(f"{x:.3f}" for x in m.rpy)}], residual {m.residual:.3f}')
        if m.gravity_error_deg is not None:
            where += f', gravity within {m.gravity_error_deg:.1f} deg'
        if m.unobservable:
            where += '; unobservable: ' + ', '.join(m.unobservable)
        if m.note:
            where += f'; {m.note}'
        lines.append(f'su_{m.su_id}: {where}')
    return lines


def mount_errors(truth, mounts):
    """
    Return per unit {su_id, link, true_link, link_right, position_mm, normal_deg}.

    ``truth``: a RobotModel of the robot with its true skin. Links are compared by the
    body that moves them (a link fixed to another is on its body).
    """
    true_mounts = truth.unit_mounts()
    rows = []
    for m in mounts:
        body, t, rotation = true_mounts[m.su_id]
        row = {'su_id': m.su_id, 'status': m.status, 'link': m.link,
               'true_link': truth.link_of(body), 'link_right': None,
               'position_mm': None, 'normal_deg': None}
        if m.status != 'excluded':
            row['link_right'] = truth.body_of_link(m.link) == body
            if row['link_right']:
                # both in the body's frame: the estimate's link is the body's own
                row['position_mm'] = float(np.linalg.norm(np.asarray(m.xyz) - t) * 1000.0)
                cosine = (m.rotation @ [0.0, 0.0, 1.0]) @ (rotation @ [0.0, 0.0, 1.0])
                row['normal_deg'] = float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))
        rows.append(row)
    return rows
