"""The shared core below every other package: planar poses and angles.

Everything here is plain numpy and the standard library, so perception, mapping, navigation,
robots and sim can all build on it without depending on each other.
"""
