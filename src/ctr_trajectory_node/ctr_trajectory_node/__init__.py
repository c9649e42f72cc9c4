"""Streams line, circle or waypoint goals for the tip of a concentric tube robot."""
