"""Faithful fakes of the robot's hardware (register-level PCA9685 bus, RPLidar serial emulator, lossy UDP)."""
