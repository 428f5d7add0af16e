# Joint limits of the KUKA LBR iiwa of urdf/kuka_lbr_skin.urdf, in ros2_control's and
# MoveIt's joint_limits.yaml format: the reflex mixer's acceleration (and jerk) limits,
# and what kuka_sim holds the commands to. The velocities are the URDF's. The
# accelerations leave room for the explorer's pattern (A = 0.4 rad/s at f = 2 Hz asks
# 2 pi f A of each joint). No jerk limits: the velocity interface names none.
joint_limits:
  lbr_iiwa_joint_1: {has_velocity_limits: true, max_velocity: 1.71, has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: false}
  lbr_iiwa_joint_2: {has_velocity_limits: true, max_velocity: 1.71, has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: false}
  lbr_iiwa_joint_3: {has_velocity_limits: true, max_velocity: 1.75, has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: false}
  lbr_iiwa_joint_4: {has_velocity_limits: true, max_velocity: 2.27, has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: false}
  lbr_iiwa_joint_5: {has_velocity_limits: true, max_velocity: 2.44, has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: false}
  lbr_iiwa_joint_6: {has_velocity_limits: true, max_velocity: 3.14, has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: false}
  lbr_iiwa_joint_7: {has_velocity_limits: true, max_velocity: 3.14, has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: false}
