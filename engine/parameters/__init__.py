"""Parameters: the gear set (one immutable validated object per variant), its presets and file loading,
and the run settings. Nothing here knows the equations of motion."""
