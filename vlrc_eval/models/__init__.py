"""ONNX models, sidecars, text embeddings and the on-disk output cache."""
