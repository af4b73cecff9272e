"""The fleet floor: a road-condition map from many passes of several vehicles.

- :mod:`~roadpipe.fleet.network`: the road network (links in a local metric CRS), read from
  GeoJSON/GeoPackage or built from the drives' own tracks;
- :mod:`~roadpipe.fleet.simulate`: seeded simulated networks and GPS passes with their truth;
- :mod:`~roadpipe.fleet.matching`: each drive's fixes matched to links (link, direction,
  station along the link);
- :mod:`~roadpipe.fleet.passes`: true per-link profiles, the road under a pass, a pass cut per
  link by its matched stationing;
- :mod:`~roadpipe.fleet.registration`: the passes over a link aligned to each other by their
  reconstructed profiles (offset, distance scale, quality);
- :mod:`~roadpipe.fleet.fusion`: per link and 10 m / 100 m segment, the fused profile and IRI
  with an interval, each vehicle's bias removed, outliers rejected with a reason;
- :mod:`~roadpipe.fleet.change`: per segment, the IRI trend and a deterioration test between
  dated passes, and new potholes;
- :mod:`~roadpipe.fleet.outputs`: the segments' GeoPackage/GeoJSON, the per-link CSV and the
  offline HTML map.

Imports :mod:`roadpipe.io` and the floors below it. A library so far: no command or workflow.
"""
