"""Geometry: numpy-only camera models, rigid transforms, alignment and lifting."""
