"""WGS84 positions and local metres: the one map between a GPS's latitude/longitude and the
plane the stationing and the GPS simulations work in.

The plane is tangent to the WGS84 ellipsoid at an origin (east, north, up axes); points are
mapped through Earth-centred Cartesian coordinates, exactly (no spherical Earth: a sphere of
radius 6371 km makes lengths up to 0.5 % off, with latitude and heading). Over a few km the
plane's own distortion is (d / a)^2 ~ 1e-7.
"""

from __future__ import annotations

import math

import numpy as np

#: WGS84 semi-major axis [m] and flattening.
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
_E2 = WGS84_F * (2.0 - WGS84_F)


def _ecef(lat_deg, lon_deg):
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    n = WGS84_A / np.sqrt(1.0 - _E2 * np.sin(lat) ** 2)
    return np.stack([n * np.cos(lat) * np.cos(lon), n * np.cos(lat) * np.sin(lon),
                     n * (1.0 - _E2) * np.sin(lat)])


def _enu_axes(lat0_deg, lon0_deg):
    la, lo = math.radians(lat0_deg), math.radians(lon0_deg)
    east = np.array([-math.sin(lo), math.cos(lo), 0.0])
    north = np.array([-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)])
    up = np.array([math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)])
    return east, north, up


def local_metres(lat_deg, lon_deg, origin=None) -> tuple[np.ndarray, np.ndarray, tuple]:
    """WGS84 positions [deg] -> (east [m], north [m], origin (lat0, lon0) [deg]) on the plane
    tangent to the ellipsoid at ``origin`` (default: the positions' mean)."""
    lat, lon = np.atleast_1d(np.asarray(lat_deg, float)), np.atleast_1d(np.asarray(lon_deg, float))
    if origin is None:
        origin = (float(np.mean(lat)), float(np.degrees(np.angle(np.mean(np.exp(1j * np.radians(lon)))))))
    p = _ecef(lat, lon) - _ecef(np.array([origin[0]]), np.array([origin[1]]))
    e, n, _ = _enu_axes(*origin)
    return e @ p, n @ p, origin


def geodetic_from_local(east_m, north_m, origin) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`local_metres` for points on the ellipsoid near ``origin``: (lat, lon)
    [deg] below the tangent-plane point (east, north) (used by simulations of GPS fixes)."""
    e_ax, n_ax, _ = _enu_axes(*origin)
    east, north = np.asarray(east_m, float), np.asarray(north_m, float)
    p0 = _ecef(np.array([origin[0]]), np.array([origin[1]]))
    p = p0 + np.outer(e_ax, east.ravel()) + np.outer(n_ax, north.ravel())
    x, y, z = p
    lon = np.arctan2(y, x)
    r = np.hypot(x, y)
    lat = np.arctan2(z, r * (1 - _E2))
    for _ in range(6):                     # fixed point on the geodetic latitude (h ~ 0)
        n = WGS84_A / np.sqrt(1 - _E2 * np.sin(lat) ** 2)
        h = r / np.cos(lat) - n
        lat = np.arctan2(z, r * (1 - _E2 * n / (n + h)))
    return np.degrees(lat).reshape(east.shape), np.degrees(lon).reshape(east.shape)
