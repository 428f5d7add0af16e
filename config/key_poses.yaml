# Key poses of the default robot (kuka_lbr_skin.urdf), like the paper's poses I and II:
# a list of {joint name: position in rad}. Joints left out keep their position.
- {lbr_iiwa_joint_1: 0.0, lbr_iiwa_joint_2: 0.6, lbr_iiwa_joint_3: 0.0, lbr_iiwa_joint_4: -1.2,
   lbr_iiwa_joint_5: 0.0, lbr_iiwa_joint_6: 0.8, lbr_iiwa_joint_7: 0.0}
- {lbr_iiwa_joint_1: 0.0, lbr_iiwa_joint_2: 0.9, lbr_iiwa_joint_3: 0.0, lbr_iiwa_joint_4: -0.7,
   lbr_iiwa_joint_5: 0.0, lbr_iiwa_joint_6: 0.6, lbr_iiwa_joint_7: 0.0}
