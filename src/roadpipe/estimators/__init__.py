"""The estimators floor: trainbr, the tapped-delay networks, the linear inverse, the Kalman
smoother, self-calibration and class selection. Numbers in, numbers out: no files, no
command line, no config dicts. Imports only the physics floor and :mod:`roadpipe.io`.
"""
