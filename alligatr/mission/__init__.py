"""Missions: the model, the YAML loader, the guard language, the signals and the checks.

This package knows no engine, vehicle, OpenCV or MAVLink.
"""
