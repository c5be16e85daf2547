# Spider twin robot description: the one source of truth for geometry, mass properties, the servo
# model and the servo map. Read by spider/robot/description.py; the MJCF (spider_sim), the kinematics
# (gait), the servo layer (spider/robot/servo.py) and the real backend (spider_real) all derive from it.
# SI units (m, kg, rad, s) unless a key says otherwise (_deg, _us, _hz).
# Frames: REP 103, body x forward, y left, z up; origin at the body's geometric centre.
name: spider
body:
  size_m: [0.26, 0.16, 0.05]        # box: length, width, height (a plate with the Pi and battery)
  mass_kg: 1.30                     # plate, Pi 4, 2S LiPo, two PCA9685 boards, wiring (lidar separate)
legs:
  # Legs 0..7: L1 L2 L3 L4 (left, front to back), R1 R2 R3 R4 (right, front to back).
  # mount_m: coxa axis position in the body frame; yaw_deg: direction the leg points at coxa = 0.
  - {name: L1, mount_m: [ 0.105,  0.080, 0.0], yaw_deg:   45}
  - {name: L2, mount_m: [ 0.035,  0.080, 0.0], yaw_deg:   75}
  - {name: L3, mount_m: [-0.035,  0.080, 0.0], yaw_deg:  105}
  - {name: L4, mount_m: [-0.105,  0.080, 0.0], yaw_deg:  135}
  - {name: R1, mount_m: [ 0.105, -0.080, 0.0], yaw_deg:  -45}
  - {name: R2, mount_m: [ 0.035, -0.080, 0.0], yaw_deg:  -75}
  - {name: R3, mount_m: [-0.035, -0.080, 0.0], yaw_deg: -105}
  - {name: R4, mount_m: [-0.105, -0.080, 0.0], yaw_deg: -135}
segments:
  # Lengths along the leg: coxa (coxa axis -> femur axis, horizontal), femur (femur axis -> tibia
  # axis), tibia (tibia axis -> foot centre). Masses include the servo carried by the segment.
  coxa_m: 0.045
  femur_m: 0.085
  tibia_m: 0.130
  coxa_mass_kg: 0.075               # DS3218 femur servo (60 g) + bracket
  femur_mass_kg: 0.085              # DS3218 tibia servo (60 g) + femur plates
  tibia_mass_kg: 0.030              # tibia tube + foot
  hip_servo_mass_kg: 0.060          # the coxa servo, fixed in the body
  foot_radius_m: 0.012
  foot_friction: [1.0, 0.01, 0.001] # rubber foot on a hard floor: sliding, torsional, rolling
joints:
  # Kinematic zero: coxa along the leg's yaw, femur horizontal, tibia in line with the femur.
  # Femur and tibia are pitch joints; positive lifts the distal end (see gait/kinematics.py).
  limits_deg:
    coxa:  [-50, 50]
    femur: [-70, 85]
    tibia: [-165, -15]
  damping: 0.05                     # N m s / rad: gearbox friction, servo-like
  armature: 0.002                   # kg m^2: reflected rotor inertia of a ~1:300 gearbox
  frictionloss: 0.02                # N m
stance:
  # Neutral standing pose: foot radius from the coxa axis, body height of the coxa axes above ground.
  foot_radius_m: 0.150
  body_height_m: 0.110
lidar:
  model: RPLidar A1
  mount_m: [0.0, 0.0, 0.070]        # scan plane origin above the body centre
  mass_kg: 0.170
  rate_hz: 5.5
  samples_per_rev: 360
  range_min_m: 0.15
  range_max_m: 12.0
  range_noise_m: 0.005              # 1-sigma; RPLidar A1: < 1% of range, about 5 mm indoors
  dropout_prob: 0.01                # random no-returns
  grazing_dropout_deg: 80           # no return when the beam meets a surface beyond this incidence
servo_model:
  # DS3218 (digital, 20 kg class), datasheet at 6.8 V: 21.5 kgf cm stall, 0.14 s/60 deg; at 5 V:
  # 19 kgf cm, 0.16 s/60 deg. We run the servos at 6 V and use the conservative 5 V figures.
  name: DS3218
  stall_torque_nm: 1.863            # 19 kgf cm * 9.80665 / 100
  no_load_speed_rad_s: 6.545        # 60 deg / 0.16 s
  position_gain_nm_per_rad: 30.0    # kp of the internal position loop (torque per rad of error)
  dampratio: 1.0
  pwm_frequency_hz: 50.0
servo_boards:
  - {address: 0x40, reference_clock_hz: 25000000}   # left legs
  - {address: 0x41, reference_clock_hz: 25000000}   # right legs
servo_defaults:
  pulse_min_us: 500                 # DS3218: 500-2500 us over 180 deg
  pulse_max_us: 2500
  actuation_range_deg: 180
  # Joint angle the horn sits at when the servo is at mid range (90 deg), per joint kind.
  joint_at_mid_deg: {coxa: 0, femur: 0, tibia: -90}
servo_map:
  # One row per leg, [coxa, femur, tibia]: board index into servo_boards, channel, direction.
  # Right-side servos are mounted mirrored: their femur and tibia turn the other way.
  - {leg: L1, board: 0, channels: [0, 1, 2],    direction: [1, 1, 1]}
  - {leg: L2, board: 0, channels: [3, 4, 5],    direction: [1, 1, 1]}
  - {leg: L3, board: 0, channels: [6, 7, 8],    direction: [1, 1, 1]}
  - {leg: L4, board: 0, channels: [9, 10, 11],  direction: [1, 1, 1]}
  - {leg: R1, board: 1, channels: [0, 1, 2],    direction: [1, -1, -1]}
  - {leg: R2, board: 1, channels: [3, 4, 5],    direction: [1, -1, -1]}
  - {leg: R3, board: 1, channels: [6, 7, 8],    direction: [1, -1, -1]}
  - {leg: R4, board: 1, channels: [9, 10, 11],  direction: [1, -1, -1]}
calibration:
  # Written by `spider calibrate`: per-joint trim in servo degrees, rows L1..R4, [coxa, femur, tibia].
  trim_deg:
    - [0, 0, 0]
    - [0, 0, 0]
    - [0, 0, 0]
    - [0, 0, 0]
    - [0, 0, 0]
    - [0, 0, 0]
    - [0, 0, 0]
    - [0, 0, 0]
gait:
  # Defaults of the gait engine (gait/), overridable per run; `spider sweep` writes this section.
  pattern: tetrapod
  cycle_time_s: 0.8
  duty_factor: 0.5
  step_height_m: 0.04
  # Tuned in the twin (scripts/bench_gait.py): mean swing foot speed the DS3218s can follow, and
  # per-pattern timing (ripple/wave swing 0.3 s; their speed is bounded by the swing-speed limit).
  max_swing_speed_mps: 0.26
  patterns:
    ripple: {cycle_time_s: 1.2, duty_factor: 0.75}
    wave: {cycle_time_s: 2.4, duty_factor: 0.875}
# faults: (optional) damage of a twin's robot, honoured by the sim backend (spider_sim/faults.py);
# the real backend refuses a description that has any. One fault per servo and one per leg; names
# as in servo_map, units in the keys (spider/robot/faults.py, docs/robot.md "Faults"):
# faults:
#   - {servo: L2.femur, kind: limp}                       # no holding torque (stripped gears, dead channel)
#   - {servo: L2.tibia, kind: stuck, at_deg: -60}         # holds this joint angle whatever it is told
#   - {servo: R1.coxa, kind: weak, torque_fraction: 0.3}  # stall torque scaled, (0, 1]
#   - {servo: R1.femur, kind: slow, speed_fraction: 0.5}  # no-load speed scaled, (0, 1]
#   - {servo: L1.femur, kind: offset, offset_deg: 8}      # horn one spline off: sits 8 deg from what it is told, [-45, 45]
#   - {leg: R3, kind: missing}                            # tibia and foot gone, femur stays
#   - {leg: L4, kind: friction, sliding: 0.3}             # a worn foot: sliding friction, (0, 2]
