"""roadpipe: road-condition assessment from vehicle accelerations (Ngwangwa et al. 2010)."""

__version__ = "0.1.0"
