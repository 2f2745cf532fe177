"""The base's cameras, the marker cube, and the camera's view of the end effector."""
