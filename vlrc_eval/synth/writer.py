"""Writing a generated sequence in the KITTI Odometry layout (docs/design.md section 3) and the
ground-truth geometry as a prediction dump (docs/design.md section 2).

Layout under ``OUT``::

    sequences/SS/image_2/%06d.png   RGB of camera 2 (8-bit PNG)
    sequences/SS/velodyne/%06d.bin  float32 (x, y, z, reflectance), Velodyne frame
    sequences/SS/labels/%06d.label  SemanticKITTI labels of the scan (uint32 a point)
    sequences/SS/calib.txt          P0..P3 and Tr, KITTI odometry sequence 00's values
    sequences/SS/times.txt          seconds, one line per frame (10 Hz)
    poses/SS.txt                    T_world_cam0 (KITTI rows; world = camera 0 of frame 0)
    labels/SS/%06d.png              Cityscapes trainIds of image_2 (uint8; 10 = sky)
    gt/SS/                          the GT geometry of camera 2 as a prediction dump:
        depth/%06d.npy              (H, W) float32 z-depth, metres; 0 = sky
        poses.txt                   T_world_cam2 (KITTI rows)
        intrinsics.txt              fx fy cx cy of P2

Every file is written atomically and is byte-identical for equal inputs (PNG by OpenCV, npy by
numpy, text with fixed formats, npz archives with fixed member order and timestamps).
"""
from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from ..geometry.transforms import matmul_fixed
from ..io.atomic import atomic_path, write_bytes, write_text
from ..io.trajectories import write_kitti_poses

KITTI_WIDTH, KITTI_HEIGHT = 1241, 376  # image_2 of KITTI odometry sequence 00

# KITTI odometry sequence 00 calib.txt (rectified projections of cameras 0..3, pixels, and
# Tr = T_cam0_velo), typed from the public dataset's values.
KITTI_00_P = {
    "P0": ((7.188560000000e+02, 0.0, 6.071928000000e+02, 0.0),
           (0.0, 7.188560000000e+02, 1.852157000000e+02, 0.0),
           (0.0, 0.0, 1.0, 0.0)),
    "P1": ((7.188560000000e+02, 0.0, 6.071928000000e+02, -3.861448000000e+02),
           (0.0, 7.188560000000e+02, 1.852157000000e+02, 0.0),
           (0.0, 0.0, 1.0, 0.0)),
    "P2": ((7.188560000000e+02, 0.0, 6.071928000000e+02, 4.538225000000e+01),
           (0.0, 7.188560000000e+02, 1.852157000000e+02, -1.130887000000e-01),
           (0.0, 0.0, 1.0, 3.779761000000e-03)),
    "P3": ((7.188560000000e+02, 0.0, 6.071928000000e+02, -3.372877000000e+02),
           (0.0, 7.188560000000e+02, 1.852157000000e+02, 2.369057000000e+00),
           (0.0, 0.0, 1.0, 4.915215000000e-03)),
}
KITTI_00_TR = ((4.276802385584e-04, -9.999672484946e-01, -8.084491683471e-03, -1.198459927713e-02),
               (-7.210626507497e-03, 8.081198471645e-03, -9.999413164504e-01, -5.403984729748e-02),
               (9.999738645903e-01, 4.859485810390e-04, -7.206933692422e-03, -2.921968648686e-01))


def kitti_calibration(width: int = KITTI_WIDTH,
                      height: int = KITTI_HEIGHT) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """KITTI 00's P0..P3 for an image of (height, width), and Tr.

    At 1241 x 376 the values are KITTI's own. At another size the projections are those of the
    same cameras resampled to that grid (docs/design.md section 1's half-pixel rule,
    ``x' = (x + 0.5) * width / 1241 - 0.5``): P' = A P. Baselines are unchanged.
    Returns P: name -> (3, 4) float64, pixels; Tr: (4, 4) float64, T_cam0_velo.
    """
    sx, sy = width / KITTI_WIDTH, height / KITTI_HEIGHT
    A = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])
    P = {}
    for name, rows in KITTI_00_P.items():
        M = np.array(rows, dtype=np.float64)
        P[name] = M if (width, height) == (KITTI_WIDTH, KITTI_HEIGHT) else matmul_fixed(A, M)
    Tr = np.eye(4)
    Tr[:3] = np.array(KITTI_00_TR, dtype=np.float64)
    return P, Tr


def calib_text(P: dict[str, np.ndarray], Tr: np.ndarray) -> str:
    """calib.txt text in KITTI's format (``%.12e``, 12 values a line)."""
    lines = [f"{name}: " + " ".join(f"{v:.12e}" for v in P[name].reshape(-1))
             for name in ("P0", "P1", "P2", "P3")]
    lines.append("Tr: " + " ".join(f"{v:.12e}" for v in np.asarray(Tr)[:3].reshape(-1)))
    return "\n".join(lines) + "\n"


def times_text(n_frames: int, rate_hz: float = 10.0) -> str:
    """times.txt: one timestamp (seconds, ``%e``) per frame."""
    return "".join(f"{i / rate_hz:e}\n" for i in range(n_frames))


def write_png(path: Path, image: np.ndarray) -> None:
    """Write an (H, W) uint8/uint16 or (H, W, 3) uint8 RGB image as PNG (atomic)."""
    import cv2

    image = np.asarray(image)
    if image.ndim == 3:
        image = np.ascontiguousarray(image[:, :, ::-1])  # RGB -> OpenCV's BGR
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), image, [cv2.IMWRITE_PNG_COMPRESSION, 3]):
            raise OSError(f"{path}: OpenCV could not write the PNG")


def write_npy(path: Path, array: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        np.save(tmp, np.ascontiguousarray(array), allow_pickle=False)


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """An uncompressed ``.npz`` (members in the given order, fixed timestamps), so equal
    arrays give equal bytes and readers can memory-map the members."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, array in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_STORED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    write_bytes(path, buf.getvalue())


class KittiWriter:
    """Writes one sequence ``seq`` under ``root`` (see the module docstring for the layout)."""

    def __init__(self, root: str | Path, seq: str = "00"):
        self.root = Path(root)
        self.seq = seq
        self.labels_root = self.root / "labels"  # the pseudo labels, LABELS/SS/%06d.png
        self.gt_dir = self.root / "gt" / seq

    def frame(self, i: int, rgb: np.ndarray, labels: np.ndarray, depth: np.ndarray,
              velodyne: bytes, lidar_labels: bytes | None = None) -> None:
        """rgb: (H, W, 3) uint8 RGB of camera 2. labels: (H, W) uint8 trainIds.
        depth: (H, W) float32 z-depth of camera 2, metres (0 = no surface).
        velodyne: KITTI .bin bytes (float32 x, y, z, reflectance; Velodyne frame).
        lidar_labels: SemanticKITTI .label bytes (uint32 per point), or None."""
        from ..datasets import kitti
        from ..datasets.pseudo_labels import label_path
        from ..datasets.semantic_kitti import label_file
        from ..io.labels import write_label_png

        write_png(kitti.image_file(self.root, self.seq, i), rgb)
        write_label_png(label_path(self.labels_root, self.seq, i), labels)
        write_npy(self.gt_dir / "depth" / f"{i:06d}.npy", depth.astype(np.float32))
        write_bytes(kitti.velodyne_file(self.root, self.seq, i), velodyne)
        if lidar_labels is not None:
            write_bytes(label_file(self.root, self.seq, i), lidar_labels)

    def sequence(self, P: dict[str, np.ndarray], Tr: np.ndarray, T_world_cam0: np.ndarray,
                 T_world_cam2: np.ndarray, times: str) -> None:
        """T_world_cam0, T_world_cam2: (N, 4, 4) float64 camera-to-world (KITTI world)."""
        from ..datasets import kitti

        write_text(kitti.calib_file(self.root, self.seq), calib_text(P, Tr))
        write_text(kitti.times_file(self.root, self.seq), times)
        write_kitti_poses(kitti.poses_file(self.root, self.seq), T_world_cam0)
        write_kitti_poses(self.gt_dir / "poses.txt", T_world_cam2)
        K = P["P2"][:, :3]
        write_text(self.gt_dir / "intrinsics.txt",
                   f"{K[0, 0]:.12e} {K[1, 1]:.12e} {K[0, 2]:.12e} {K[1, 2]:.12e}\n")
