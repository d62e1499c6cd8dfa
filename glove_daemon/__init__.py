"""The glove daemon: serial glove and tracker drivers, calibration, publishing hand frames."""
