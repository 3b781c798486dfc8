"""``routes.kml``: the planned routes for Google Earth (OGC KML 2.2).

Beside ``routes.geojson``, for the operator who checks a plan in Google Earth::

    Document (the mission's name)
      Style per vehicle (its route colour, as in routes.png), task, home, no-fly
      Folder <vehicle>            one per vehicle
        Placemark route           LineString, altitudeMode absolute: the waypoints at their
                                  flown altitudes AMSL, extruded to the ground
        Placemark home            Point on the ground at the vehicle's start
        Placemark <task>          Point at the waypoint that visits it (absolute, extruded)
      Folder No-fly zones
        Placemark <zone>          Polygon on the ground, holes as innerBoundaryIs

Coordinates are ``lon,lat,alt`` (KML's order), 8 decimals (~1 mm), altitudes metres AMSL.
Elements follow the KML 2.2 schema's order (``ogckml22.xsd``), so strict readers take it.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..atomic import write_text_atomic
from .geojson import RouteLike
from .layout import LATLON_DECIMALS

__all__ = ["KML_NAMESPACE", "routes_kml", "write_routes_kml"]

KML_NAMESPACE = "http://www.opengis.net/kml/2.2"


def _kml_colour(rgba: Sequence[float], alpha: float = 1.0) -> str:
    """KML's ``aabbggrr`` hex of an RGB(A) colour in 0..1."""
    r, g, b = (max(0, min(255, round(float(c) * 255))) for c in rgba[:3])
    return f"{round(alpha * 255):02x}{b:02x}{g:02x}{r:02x}"


def _coords(points: Sequence[tuple[float, float, float]]) -> str:
    return " ".join(f"{lon:.{LATLON_DECIMALS}f},{lat:.{LATLON_DECIMALS}f},{alt:.3f}"
                    for lat, lon, alt in points)


def _sub(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    node = ET.SubElement(parent, tag)
    if text is not None:
        node.text = text
    return node


def _placemark(parent: ET.Element, name: str, style: str, description: str | None = None,
               ) -> ET.Element:
    pm = _sub(parent, "Placemark")
    _sub(pm, "name", name)
    if description:
        _sub(pm, "description", description)
    _sub(pm, "styleUrl", f"#{style}")
    return pm


def _point(pm: ET.Element, lat: float, lon: float, alt: float | None) -> None:
    """A Point on the ground (``alt`` None) or at ``alt`` m AMSL, extruded to the ground."""
    pt = _sub(pm, "Point")
    if alt is None:
        _sub(pt, "altitudeMode", "clampToGround")
        _sub(pt, "coordinates", _coords([(lat, lon, 0.0)]))
    else:
        _sub(pt, "extrude", "1")
        _sub(pt, "altitudeMode", "absolute")
        _sub(pt, "coordinates", _coords([(lat, lon, alt)]))


def _style(doc: ET.Element, ident: str, *, line: str | None = None, width: float = 2.0,
           poly: str | None = None, icon: str | None = None, scale: float = 1.0) -> None:
    st = _sub(doc, "Style")
    st.set("id", ident)
    if icon is not None:  # IconStyle, LineStyle, PolyStyle: the schema's order
        ic = _sub(st, "IconStyle")
        _sub(ic, "color", icon)
        _sub(ic, "scale", f"{scale:g}")
    if line is not None:
        ls = _sub(st, "LineStyle")
        _sub(ls, "color", line)
        _sub(ls, "width", f"{width:g}")
    if poly is not None:
        ps = _sub(st, "PolyStyle")
        _sub(ps, "color", poly)


def routes_kml(routes: Sequence[RouteLike], no_fly: Sequence[Any] = (), *,
               name: str = "gcs-planner routes") -> str:
    """The KML 2.2 document of ``routes`` and the no-fly zones (see the module docstring).

    Parameters
    ----------
    routes : sequence of RouteLike
        ``stitch.StitchedRoute`` objects: vehicle (with ``lat_deg``/``lon_deg`` for home, or
        a name: home is then the first waypoint), tasks, waypoints, length_m.
    no_fly : sequence
        Zones with ``name``, ``polygon`` and optional ``holes`` of (lat, lon) vertices
        (``mission.NoFlyZone``).
    name : str
        The document's name (the mission's).
    """
    from ..plots import colours

    kml = ET.Element("kml", xmlns=KML_NAMESPACE)
    doc = _sub(kml, "Document")
    _sub(doc, "name", name)
    _sub(doc, "open", "1")
    palette = colours(len(routes))
    for k, colour in enumerate(palette):
        _style(doc, f"route-{k}", line=_kml_colour(colour), width=3.0,
               poly=_kml_colour(colour, alpha=0.25))
    _style(doc, "task", icon="ff00ffff", scale=0.8)
    _style(doc, "home", icon="ffffffff", scale=1.1)
    _style(doc, "no-fly", line="ff0000cc", width=2.0, poly="590000ff")
    for k, route in enumerate(routes):
        vehicle = route.vehicle
        vname = str(getattr(vehicle, "name", vehicle))
        folder = _sub(doc, "Folder")
        _sub(folder, "name", vname)
        wps = list(route.waypoints)
        line = _placemark(folder, f"{vname} route", f"route-{k}",
                          f"{len(route.tasks)} tasks, {route.length_m / 1000:.2f} km flown "
                          f"(3D, {len(wps)} waypoints); altitudes AMSL")
        if len(wps) > 1:
            ls = _sub(line, "LineString")
            _sub(ls, "extrude", "1")
            _sub(ls, "altitudeMode", "absolute")
            _sub(ls, "coordinates", _coords([(w.lat_deg, w.lon_deg, w.alt_amsl_m) for w in wps]))
        else:  # a vehicle without tasks stays home
            _point(line, wps[0].lat_deg, wps[0].lon_deg, wps[0].alt_amsl_m)
        home_lat = getattr(vehicle, "lat_deg", wps[0].lat_deg)
        home_lon = getattr(vehicle, "lon_deg", wps[0].lon_deg)
        _point(_placemark(folder, f"{vname} home", "home"), home_lat, home_lon, None)
        tasks = set(route.tasks)
        for w in wps:
            if w.task in tasks:
                pm = _placemark(folder, str(w.task), "task",
                                f"visited by {vname} at {w.alt_amsl_m:.1f} m AMSL")
                _point(pm, w.lat_deg, w.lon_deg, w.alt_amsl_m)
    if no_fly:
        folder = _sub(doc, "Folder")
        _sub(folder, "name", "No-fly zones")
        for zone in no_fly:
            pm = _placemark(folder, str(zone.name), "no-fly")
            poly = _sub(pm, "Polygon")
            _sub(poly, "tessellate", "1")
            _sub(poly, "altitudeMode", "clampToGround")
            for tag, ring in [("outerBoundaryIs", zone.polygon),
                              *(("innerBoundaryIs", h) for h in getattr(zone, "holes", ()))]:
                closed = [(float(lat), float(lon), 0.0) for lat, lon in [*ring, ring[0]]]
                _sub(_sub(_sub(poly, tag), "LinearRing"), "coordinates", _coords(closed))
    ET.indent(kml, space=" ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(kml, encoding="unicode") + "\n"


def write_routes_kml(path: str | os.PathLike[str], routes: Sequence[RouteLike],
                     no_fly: Sequence[Any] = (), *, name: str = "gcs-planner routes") -> Path:
    """Write ``routes.kml`` atomically (see :func:`routes_kml`).

    Returns
    -------
    Path
        The written file.
    """
    return write_text_atomic(path, routes_kml(routes, no_fly, name=name))
