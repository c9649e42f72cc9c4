"""Simulated concentric tube robot node (joint deltas in; joints, tip, backbone out)."""
