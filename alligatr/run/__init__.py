"""A run: the mission flown, one loop over declared parts."""
