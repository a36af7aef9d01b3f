"""Robot, motor, drive and gearbox data files shipped with energyopt (the repository's robots/ folder)."""
