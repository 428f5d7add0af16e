"""
A tile against the kinematic truth: how far its weights are from what the robot says.

The truth at a tile's pose is each unit's translational Jacobian in its own frame, C
(3 x n_dof, m/rad, from the URDF: ``skin_reflex.sim.kinematics``). From it:

- the ideal lateral weight, ``w* = -C_z / (|C_x| + |C_y| + |C_z|)`` per joint (eq. 6's
  ratio of amplitudes, signed as eq. 6 signs it: a joint whose positive velocity moves
  the unit along its -z, away from what it senses, weighs positive), 0 where the joint
  cannot move the unit;
- the normal fraction of a command: how much of the unit's resulting velocity
  ``v = C omega`` is straight along its -z, ``-v_z / |v|`` (1: straight away);
- the normal reach: the largest normal fraction any command can give, the length of
  -z's projection onto the range of C (a unit on the first segment, moved only by the
  first joint, only ever moves sideways: its reach is the cosine of its tilt).

``compare_tile`` measures a tile: mean |w - w*|, the share of cells with |w*| >= 0.1 whose
sign is right, mean |w| where w* = 0, and, per unit touched alone with rho = 1, the
command the mixer would give (eq. 8, clamped as the mixer clamps) and its normal
fraction.
"""

import numpy as np
from skin_reflex.core import reaction

# a joint whose |C| (m/rad, summed over the axes) is below this cannot move the unit
STILL_M_PER_RAD = 1e-6
# cells whose ideal weight is at least this large count for the sign agreement
SIGN_CELL_MIN = 0.1


def ideal_lateral(jacobian):
    """Return w* per joint (n_dof,) of a unit's Jacobian (3 x n_dof, unit frame)."""
    c = np.asarray(jacobian, dtype=np.float64)
    total = np.abs(c).sum(axis=0)
    moves = total > STILL_M_PER_RAD
    return np.where(moves, -c[2] / np.where(moves, total, 1.0), 0.0)


def normal_fraction(jacobian, omega):
    """Return -v_z / |v| of the unit's velocity v = C omega; NaN if it does not move."""
    v = np.asarray(jacobian, dtype=np.float64) @ np.asarray(omega, dtype=np.float64)
    speed = float(np.linalg.norm(v))
    return -v[2] / speed if speed > STILL_M_PER_RAD * 1e-3 else float('nan')


def normal_reach(jacobian):
    """Return the largest normal fraction any joint velocity gives the unit (0 to 1)."""
    basis, values, _ = np.linalg.svd(np.asarray(jacobian, dtype=np.float64),
                                     full_matrices=False)
    basis = basis[:, values > STILL_M_PER_RAD]
    return float(np.linalg.norm(basis[2]))


def single_touch_commands(lateral, psi=reaction.DEFAULT_PSI, max_velocity_rad_s=0.5):
    """
    Return the command (units x n_dof) of each unit touched alone with rho = 1.

    Eqs. 7 and 8 as the mixer computes them: rho_i = psi, omega = w_i rho_i, clamped.
    """
    lateral = np.asarray(lateral, dtype=np.float64)
    return np.array([reaction.clamp_velocities(
        reaction.map_to_joint_velocities(lateral, np.eye(len(lateral))[i] * psi),
        max_velocity_rad_s) for i in range(len(lateral))]).reshape(lateral.shape)


def compare_tile(lateral, truth, stored=None, psi=reaction.DEFAULT_PSI,
                 max_velocity_rad_s=0.5):
    """
    Measure one tile against the kinematics at its pose; return a dict of figures.

    ``lateral``: the tile's weights (units x n_dof); ``truth``: the URDF's Jacobians,
    units x 3 x n_dof, same unit and joint order; ``stored``: the tile's own Jacobians
    (same shape) or None. Units the arm cannot move at all count nowhere.
    """
    lateral = np.asarray(lateral, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    ideal = np.array([ideal_lateral(c) for c in truth]).reshape(lateral.shape)
    movable = np.abs(truth).sum(axis=(1, 2)) > STILL_M_PER_RAD
    cells = np.broadcast_to(movable[:, None], lateral.shape)
    error = np.abs(lateral - ideal)[cells]
    strong = cells & (np.abs(ideal) >= SIGN_CELL_MIN)
    still = cells & (ideal == 0.0)
    figures = {
        'mean_abs_err': _mean(error),
        'sign_agreement': _mean(np.sign(lateral[strong]) == np.sign(ideal[strong])),
        'spurious': _mean(np.abs(lateral[still])),
        'jacobian_error': None,
        'ideal_lateral': ideal.tolist(),
    }
    if stored is not None:
        stored = np.asarray(stored, dtype=np.float64)
        errors = [float(np.linalg.norm(s - t) / np.linalg.norm(t))
                  for s, t, m in zip(stored, truth, movable) if m]
        figures['jacobian_error'] = _mean(np.array(errors))
    omega = {'lateral_eq8': single_touch_commands(lateral, psi, max_velocity_rad_s)}
    # the normal reaction needs the tile's own Jacobians; without them the mixer falls
    # back to eq. 8, and so does this measure
    omega['normal_dls'] = (omega['lateral_eq8'] if stored is None else np.array([
        reaction.clamp_velocities(reaction.normal_velocities(c, psi), max_velocity_rad_s)
        for c in stored]))
    figures['omega'] = {name: values.tolist() for name, values in omega.items()}
    figures['normal_fraction'] = {
        name: [None if not m else _finite(normal_fraction(c, w))
               for c, w, m in zip(truth, values, movable)]
        for name, values in omega.items()}
    figures['normal_reach'] = [normal_reach(c) if m else None for c, m in zip(truth, movable)]
    return figures


def _mean(values):
    values = np.asarray(values, dtype=np.float64)
    return float(values.mean()) if values.size else None


def _finite(value):
    return float(value) if np.isfinite(value) else None
