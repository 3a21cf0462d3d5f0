"""Ranges beyond which a number is a typo, not a platform: shared by the command line's options
and the calibration files, so ``--yaw 720`` and ``yaw_deg = 720`` are refused alike. Imports
nothing, so the CLI can use it at start-up."""

# One metre: ten times the platform's reach. A pose farther from the base is a typo.
POSITION_LIMIT_MM = 1000.0
ANGLE_LIMIT_DEG = 180.0  # plate angles: beyond +-180 deg the same orientation has another name
# The XM430's extended position mode spans +-256 turns: no servo has a joint angle beyond it.
JOINT_LIMIT_DEG = 256 * 360.0
# A trajectory's dwell at each waypoint, the file's dwell_s or --dwell: under a tenth of a
# second the object cannot get there and the last quarter's MSE means nothing; over ten minutes
# per waypoint is a typo (a 40-waypoint letter would take hours).
DWELL_MIN_S = 0.1
DWELL_MAX_S = 600.0
# A checkerboard's inner corners per side (calibrate camera's --board): OpenCV's detector needs
# more than 2; above 100 is more than any printed board has and than a camera frame resolves (a
# typo of 100000x100000 asked numpy for the board's 1e10 corners, 112 GiB).
MIN_BOARD_CORNERS = 3
MAX_BOARD_CORNERS = 100
