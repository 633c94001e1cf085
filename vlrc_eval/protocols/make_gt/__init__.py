"""``vlrc-eval make-gt``: ground truth the datasets do not ship, one module a kind:
``kitti_depth`` (sparse depth from the Velodyne scans) and ``scannet`` (the 3D benchmark
files from ScanNet scene folders)."""
