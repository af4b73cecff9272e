"""The fleet floor: a road network, simulated networks and passes, and map matching of each
drive's GPS track to the network's links (link, direction, station along the link).

Imports :mod:`roadpipe.io` and the floors below it; the later stages of the fleet map
(registering passes, fusing them per segment, change detection, map output) build on it.
"""
