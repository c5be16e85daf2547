"""spider_real: the hardware backend (PCA9685 servo boards, RPLidar) and its lifecycle.

``RealRobot`` implements spider.robot.hal.Robot; the I2C bus (Blinka) is opened lazily inside it, so this
package imports on any PC.
"""
