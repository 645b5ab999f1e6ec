"""Rendering: the camera model and exact ray casting of the shelf and its objects."""
