"""The KITTI Odometry layout's file and folder names (docs/design.md section 3).

Standard library only, so that the command-line help can name the layout without loading
numpy; datasets/kitti.py builds every path from these names and re-exports them.
"""
SEQUENCES = "sequences"
IMAGE_DIR = "image_2"
VELODYNE_DIR = "velodyne"
CALIB_FILE = "calib.txt"
TIMES_FILE = "times.txt"
POSES_DIR = "poses"
# the layout in words, for help strings and messages
LAYOUT = f"ROOT/{SEQUENCES}/SS/{{{VELODYNE_DIR},{IMAGE_DIR},{CALIB_FILE}}}"
IMAGES_HINT = f"ROOT/{SEQUENCES}/SS/{IMAGE_DIR}"
CALIB_HINT = f"ROOT/{SEQUENCES}/SS/{CALIB_FILE}"
POSES_HINT = f"ROOT/{POSES_DIR}/SS.txt"
