"""The physics floor: ISO 8608 roads, the vehicle models and their simulation, filters,
the assessment (PSD, class, IRI), roughness indices, profile file formats and defects.

Imports only :mod:`roadpipe.io` and each other.
"""
