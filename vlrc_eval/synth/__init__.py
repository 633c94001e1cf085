"""The synthetic street of ``vlrc-eval synth``: procedural meshes with Cityscapes trainIds
(:mod:`.scene`), the camera path (:mod:`.trajectory`), Open3D ray casting of depth, labels and
RGB (:mod:`.raycast`), a 64-beam LiDAR (:mod:`.lidar`), the KITTI-layout writer
(:mod:`.writer`) and the small colour model (:mod:`.model`). Same layer as ``io``/``models``;
Open3D and onnx are imported inside the functions that use them."""
