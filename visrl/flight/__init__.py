"""Flight tests: the emulator, MAVLink flight logs, calibration from real logs, the emulated flights."""
