"""Faithful stand-ins for the robot's hardware, for tests, benchmarks and trying the real backend on a PC.

``pca9685_bus.FakeI2CBus``: a register-level I2C bus with PCA9685 chips that the real Adafruit driver
accepts (MODE1 auto-increment, prescale, LED registers). ``rplidar_emulator.RPLidarEmulator``: a
pseudo-terminal that speaks Slamtec's RPLidar protocol to the real adafruit_rplidar library.
No hardware library is imported here.
"""
