"""Mission inputs from GIS files: the features of GeoJSON, KML/KMZ, Shapefile, GeoPackage or
CSV (lat/lon columns) layers, in WGS84 whatever CRS the file is in.

Operators draw their points of interest and restricted areas in QGIS or Google Earth, or get
airspace from a service as GeoJSON; the mission file points at those files
(``tasks: {file: poles.geojson, name: pole_id}``, see :mod:`gcs_planner.mission`).  This
module only reads: :func:`read_layers` returns each layer's features with a WGS84 geometry
and their properties; turning them into tasks, vehicles and no-fly zones (and validating
their fields) is the mission schema's job.

The reader is pyogrio (GDAL's OGR, vectorised; measured against fiona in
docs/benchmarks.md, "GIS inputs"): its wheel brings GDAL with the LIBKML driver, so KMZ and
Google Earth's folders read directly.  Geometries arrive as WKB and are decoded by shapely;
coordinates are transformed with rasterio's PROJ (the one the DEM goes through).

Every error is one line naming the file, the layer and the feature (index in its layer,
0-based, and name where it has one): ``poles.gpkg: layer 'poles': feature 3 (P-17): ...``.
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MissionError

__all__ = ["Feature", "GisError", "GisLayer", "read_layers"]

#: Drivers whose several layers are one user's drawing (Google Earth folders): read together.
_ALL_LAYER_DRIVERS = ("LIBKML", "KML")
#: Drivers whose coordinates are WGS84 longitude/latitude when the file declares no CRS
#: (RFC 7946; KML 2.2; a CSV's lat/lon columns).
_WGS84_DRIVERS = ("GeoJSON", "GeoJSONSeq", "LIBKML", "KML", "CSV", "GPX")
#: CSV column names tried for the coordinates (GDAL compares them case-insensitively).
_LAT_COLUMNS = ("lat", "latitude")
_LON_COLUMNS = ("lon", "long", "longitude", "lng")
#: Shapefile (dBASE) field names are cut to 10 characters by whatever writes them.
_DBF_NAME_CHARS = 10


class GisError(MissionError):
    """A GIS input file cannot be read or holds something a mission cannot use."""


@dataclass(frozen=True)
class Feature:
    """One feature of a layer.

    Attributes
    ----------
    index : int
        Position in its layer (0-based), as error messages give it.
    geometry : shapely geometry or None
        In WGS84 (x = longitude, y = latitude), 2D; None when the feature has none.
    properties : dict
        Field name -> value (None where the file has no value).
    """

    index: int
    geometry: Any
    properties: dict[str, Any]


@dataclass(frozen=True)
class GisLayer:
    """The features of one layer of a GIS file."""

    path: Path
    name: str
    driver: str
    fields: tuple[str, ...]
    features: list[Feature]

    def where(self, feature: Feature, name: str | None = None) -> str:
        """``"<file>: layer '<layer>': feature <i> (<name>)"`` for messages."""
        label = f" ({name})" if name else ""
        return f"{self.path}: layer '{self.name}': feature {feature.index}{label}"

    def field(self, wanted: str) -> str | None:
        """The layer's field called ``wanted``: the exact name, else the one name equal to it
        ignoring case, else (Shapefile) the one its first 10 characters were cut to.

        Raises
        ------
        GisError
            Several fields match ``wanted`` once case is ignored.
        """
        if wanted in self.fields:
            return wanted
        folded = [f for f in self.fields if f.casefold() == wanted.casefold()]
        if not folded and self.driver == "ESRI Shapefile" and len(wanted) > _DBF_NAME_CHARS:
            cut = wanted[:_DBF_NAME_CHARS].casefold()
            folded = [f for f in self.fields if f.casefold() == cut]
        if len(folded) > 1:
            raise GisError(f"{self.path}: layer '{self.name}': fields {', '.join(folded)} "
                           f"all read as '{wanted}'; rename all but one")
        return folded[0] if folded else None


def warn(message: str) -> None:
    """An oddity in an input that was accepted anyway: one line on stderr."""
    print(f"gcs-planner: warning: {message}", file=sys.stderr, flush=True)


def read_layers(path: str | os.PathLike[str], *, layer: str | None = None,
                crs: str | None = None, lat_column: str | None = None,
                lon_column: str | None = None) -> list[GisLayer]:
    """Read the features of a GIS file, their geometries in WGS84.

    Parameters
    ----------
    path : path-like
        GeoJSON, KML or KMZ, Shapefile (``.shp`` beside its ``.dbf``/``.shx``/``.prj``),
        GeoPackage, CSV with latitude and longitude columns, or anything else GDAL's OGR
        reads.
    layer : str, optional
        The layer to read.  Without it a file of one layer gives that layer, a KML/KMZ all
        of its layers (Google Earth folders), any other file of several layers is an error
        that lists them.
    crs : str, optional
        The CRS of the coordinates (``EPSG:32617``, a WKT or PROJ string): for a file that
        declares none (a Shapefile without ``.prj``) or declares a wrong one.  Without it
        and without a declared CRS, coordinates are taken as WGS84 longitude/latitude (a
        warning for a format that does not define them so).
    lat_column, lon_column : str, optional
        CSV columns of the coordinates; default the first of ``lat``/``latitude`` and
        ``lon``/``long``/``longitude``/``lng`` (any case).

    Returns
    -------
    list of GisLayer
        In file order; features in layer order.

    Raises
    ------
    GisError
        One line naming the file (and layer, feature): not found, not a GIS file GDAL
        reads, an unknown layer, several layers and none chosen, no features, an
        invalid geometry (an unclosed ring), an unknown CRS, coordinates that cannot be
        transformed to WGS84 or are not longitude/latitude.
    """
    import pyogrio
    from pyogrio.errors import DataLayerError, DataSourceError

    path = Path(path)
    if not path.exists():
        raise GisError(f"{path}: file not found")
    if path.is_file() and path.stat().st_size == 0:
        raise GisError(f"{path}: the file is empty")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            listed = [str(name) for name, _ in pyogrio.list_layers(path)]
    except (DataSourceError, DataLayerError) as exc:
        raise GisError(f"{path}: cannot read it as a GIS file ({_gdal_message(exc)}); give "
                       "GeoJSON, KML/KMZ, a Shapefile, a GeoPackage or a CSV with lat/lon "
                       "columns") from None
    if not listed:
        raise GisError(f"{path}: the file has no layer (no features)")
    open_options: dict[str, str] = {}
    if path.suffix.lower() in (".csv", ".tsv", ".txt"):
        open_options = {"X_POSSIBLE_NAMES": lon_column or ",".join(_LON_COLUMNS),
                        "Y_POSSIBLE_NAMES": lat_column or ",".join(_LAT_COLUMNS),
                        "KEEP_GEOM_COLUMNS": "NO"}
    if layer is not None:
        if layer not in listed:
            raise GisError(f"{path}: has no layer '{layer}' (its layers: {', '.join(listed)})")
        names = [layer]
    elif len(listed) == 1:
        names = listed
    else:
        driver = _driver(path, listed[0])
        if driver not in _ALL_LAYER_DRIVERS:
            raise GisError(f"{path}: has {len(listed)} layers ({', '.join(listed)}); choose "
                           "one with layer: in the mission file")
        names = listed
    layers = [_read_layer(path, name, crs, open_options) for name in names]
    if not any(lyr.features for lyr in layers):
        which = f"layer '{names[0]}'" if len(names) == 1 else "its layers"
        raise GisError(f"{path}: {which} holds no feature")
    return layers


def _driver(path: Path, layer: str) -> str:
    import pyogrio

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return str(pyogrio.read_info(path, layer=layer)["driver"])


def _gdal_message(exc: Exception) -> str:
    """GDAL's first sentence, without its advice on driver prefixes."""
    text = " ".join(str(exc).split()).split("; It might help")[0].rstrip(".")
    return text.replace(" being in ", " ") or type(exc).__name__


def _read_layer(path: Path, name: str, crs: str | None,
                open_options: dict[str, str]) -> GisLayer:
    import pyogrio.raw
    import shapely
    from pyogrio.errors import DataLayerError, DataSourceError, FieldError, GeometryError

    try:
        with warnings.catch_warnings():
            # GDAL's own notes (an unclosed ring it accepted, a field it truncated): what
            # matters of them is reported below, per feature.
            warnings.simplefilter("ignore")
            meta, _, wkb, columns = pyogrio.raw.read(path, layer=name, **open_options)
    except (DataSourceError, DataLayerError, FieldError, GeometryError) as exc:
        raise GisError(f"{path}: layer '{name}': cannot read it ({_gdal_message(exc)})") from None
    driver = str(_driver(path, name))
    fields = tuple(str(f) for f in meta["fields"])
    count = len(columns[0]) if columns else (0 if wkb is None else len(wkb))
    raw = np.full(count, None, dtype=object) if wkb is None else wkb
    geoms = shapely.from_wkb(raw, on_invalid="ignore")
    properties = [{f: _plain(col[i]) for f, col in zip(fields, columns)} for i in range(count)]
    layer = GisLayer(path, name, driver, fields, [])
    for i in np.flatnonzero(shapely.is_missing(geoms) & (raw != None)):  # noqa: E711
        feature = Feature(int(i), None, properties[i])
        raise GisError(f"{layer.where(feature, _label(layer, feature))}: its geometry is "
                       f"invalid: {_decode_problem(raw[i])}")
    geoms = shapely.force_2d(geoms)
    source = crs if crs is not None else meta.get("crs")
    geoms = _to_wgs84(layer, geoms, properties, source)
    layer.features.extend(Feature(i, None if shapely.is_missing(g) else g, properties[i])
                          for i, g in enumerate(geoms))
    return layer


def _plain(value: Any) -> Any:
    """A column value as a plain Python value; None for nulls (NaN, NaT, masked)."""
    if value is None:
        return None
    if isinstance(value, np.generic):
        if np.issubdtype(value.dtype, np.datetime64):
            return None if np.isnat(value) else str(value)
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return value


def _label(layer: GisLayer, feature: Feature) -> str | None:
    """The feature's own name (a ``name`` field of any case), for messages."""
    try:
        field = layer.field("name")
    except GisError:
        return None
    value = feature.properties.get(field) if field else None
    return str(value).strip() or None if value is not None else None


def _decode_problem(wkb: bytes) -> str:
    import shapely

    try:
        shapely.from_wkb(wkb)
    except shapely.errors.GEOSException as exc:
        text = str(exc)
        if "closed" in text:
            return ("a ring is not closed (its last vertex must repeat its first); close "
                    "the outline")
        return text.split(":", 1)[-1].strip()
    return "it cannot be decoded"


def _to_wgs84(layer: GisLayer, geoms: np.ndarray, properties: Sequence[dict[str, Any]],
              source: str | None) -> np.ndarray:
    """The layer's geometries in WGS84 longitude/latitude (checked to be such)."""
    import shapely
    from rasterio.crs import CRS
    from rasterio.errors import CRSError

    coords = shapely.get_coordinates(geoms)
    if source is None:
        if layer.driver not in _WGS84_DRIVERS:
            degrees = bool((np.abs(coords[:, 0]) <= 180.0).all()
                           and (np.abs(coords[:, 1]) <= 90.0).all())
            if not degrees:
                raise GisError(f"{layer.path}: layer '{layer.name}': declares no CRS and its "
                               "coordinates are not longitude/latitude degrees; give the CRS "
                               "with crs: (e.g. crs: EPSG:32617) in the mission file")
            warn(f"{layer.path}: layer '{layer.name}': declares no CRS (a Shapefile without "
                 ".prj?); its coordinates are taken as WGS84 longitude/latitude")
        return _checked_degrees(layer, geoms, properties)
    try:
        src = CRS.from_user_input(source)
    except CRSError as exc:
        raise GisError(f"{layer.path}: layer '{layer.name}': unknown CRS {source!r} "
                       f"({_gdal_message(exc)})") from None
    if src != CRS.from_epsg(4326) and coords.size:
        from rasterio.warp import transform

        def to_wgs84(xy: np.ndarray) -> np.ndarray:
            lon, lat = transform(src, "EPSG:4326", xy[:, 0], xy[:, 1])
            return np.column_stack([lon, lat])

        geoms = shapely.transform(geoms, to_wgs84)
    return _checked_degrees(layer, geoms, properties)


def _checked_degrees(layer: GisLayer, geoms: np.ndarray,
                     properties: Sequence[dict[str, Any]]) -> np.ndarray:
    """``geoms`` after checking that every coordinate is a finite longitude/latitude."""
    import shapely

    coords, owner = shapely.get_coordinates(geoms, return_index=True)
    bad = ~(np.isfinite(coords).all(axis=1) & (np.abs(coords[:, 0]) <= 180.0)
            & (np.abs(coords[:, 1]) <= 90.0))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        feature = Feature(int(owner[k]), None, properties[int(owner[k])])
        lon, lat = coords[k]
        raise GisError(f"{layer.where(feature, _label(layer, feature))}: coordinate "
                       f"({lon:g}, {lat:g}) is not a WGS84 longitude, latitude "
                       "(wrong or missing CRS? give it with crs: in the mission file)")
    return geoms
