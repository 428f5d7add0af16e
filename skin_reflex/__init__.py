"""skin_reflex: touch reflexes for a robot covered in artificial skin."""
