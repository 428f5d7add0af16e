"""The pybullet stand-in for the KUKA LBR and its HEX-O-SKIN."""
