"""Navigation behaviours: the fuzzy goal controller and the ATRV-mini motion algorithm."""
