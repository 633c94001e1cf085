"""`pip install` alone is enough for open3d: libusb comes from the libusb-package wheel."""
import subprocess
import sys


def test_open3d_imports_through_lazy_loader():
    code = ("from vlrc_eval._lazy import open3d; o3d = open3d(); "
            "import numpy as np; pc = o3d.geometry.PointCloud("
            "o3d.utility.Vector3dVector(np.zeros((3, 3)))); print(len(pc.points))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-500:]
    assert out.stdout.strip() == "3"
