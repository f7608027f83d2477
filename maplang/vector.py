"""Vector inputs: read line and polygon layers and burn polygons into a raster.

Files are read with pyogrio (GDAL/OGR: shapefile, GeoPackage, GeoJSON, FlatGeobuf, ...), the
geometries decoded with ``shapely.from_wkb``, reprojected with pyproj when the layer's CRS
differs from the map's, and polygons rasterised with ``rasterio.features.rasterize`` (a cell is
inside when its centre is). A layer without a CRS is taken to be in the map's CRS; a map without
a CRS takes the layer as it is.

Every bad input raises :class:`VectorReadError` (an :class:`~maplang.errors.InputError`) naming
the file; a missing file raises ``FileNotFoundError``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import InputError
from .field import Field
from .grid import Grid

__all__ = [
    "VectorReadError",
    "read_geometries",
    "read_polygons",
    "read_polyline",
    "rasterize_polygons",
]

#: suffixes read as polygon layers where a raster or a vector file may be given
POLYGON_SUFFIXES = (".shp", ".gpkg", ".geojson", ".json", ".kml", ".gml", ".fgb")


class VectorReadError(InputError):
    """A vector file cannot be read, holds the wrong geometry, or cannot be put on the map.

    Parameters
    ----------
    message : str
        One or two lines naming the file and what is wrong.

    Returns
    -------
    VectorReadError
        An :class:`~maplang.errors.InputError` (a bad input, not a bug).

    Examples
    --------
    >>> from maplang.errors import InputError
    >>> issubclass(VectorReadError, InputError)
    True
    """


def _grid_of(like) -> Grid | None:
    if like is None:
        return None
    return like.grid if isinstance(like, Field) else like


def read_geometries(path, like=None, layer=None, what="vector file") -> list:
    """Shapely geometries of a vector layer, in the CRS of ``like`` (a Field or Grid) if given.

    A layer in another CRS is reprojected with pyproj (``shapely.transform``); one whose CRS
    cannot be transformed to the map's raises naming both CRSs. Null geometries are dropped.

    Parameters
    ----------
    path : str or os.PathLike
        Vector file (any format GDAL/OGR reads).
    like : Field or Grid, optional
        The map whose CRS the geometries are returned in (none: the layer's own).
    layer : str or int, optional
        Layer name or index (default the first).
    what : str, optional
        What the file is, for error messages (e.g. a parameter name).

    Returns
    -------
    list of shapely.Geometry
        The layer's non-null geometries, in file order.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    VectorReadError
        The file cannot be read as a vector layer, or cannot be reprojected to the map's CRS.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import shapely
    >>> d = tempfile.TemporaryDirectory()
    >>> path = Path(d.name) / "area.geojson"
    >>> _ = path.write_text(shapely.to_geojson(shapely.box(0.0, 10.0, 10.0, 20.0)))
    >>> [g.wkt for g in read_geometries(path)]
    ['POLYGON ((10 10, 10 20, 0 20, 0 10, 10 10))']
    >>> d.cleanup()
    """
    import pyogrio.raw
    import shapely

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{what}: no such file: {path}")
    try:
        meta, _fids, wkbs, _fields = pyogrio.raw.read(str(path), layer=layer)
    except Exception as exc:  # pyogrio raises DataSourceError, DataLayerError, ...
        raise VectorReadError(f"{what}: cannot read {path} as a vector file: {exc}") from exc
    geoms = [
        g
        for g in shapely.from_wkb(np.asarray(wkbs if wkbs is not None else [], dtype=object))
        if g is not None
    ]
    grid = _grid_of(like)
    crs = meta.get("crs")
    if grid is not None and grid.crs is not None and crs:
        from pyproj import CRS, Transformer

        src = CRS.from_user_input(crs)
        if src != grid.crs:
            try:
                tr = Transformer.from_crs(src, grid.crs, always_xy=True)
                geoms = [
                    shapely.transform(
                        g,
                        lambda xy: np.column_stack(tr.transform(xy[:, 0], xy[:, 1], errcheck=True)),
                    )
                    for g in geoms
                ]
            except Exception as exc:
                raise VectorReadError(
                    f"{what}: {path} is in {src.name}, the map in {grid.crs.name}, and cannot be "
                    f"reprojected ({exc}); reproject it to the map's CRS"
                ) from exc
    return geoms


def read_polygons(path, like=None, layer=None, what="polygons") -> list:
    """The polygons of a vector layer (Polygon/MultiPolygon features) as shapely geometries in
    the map's CRS (see :func:`read_geometries`); any other geometry type raises.

    Parameters
    ----------
    path : str or os.PathLike
        Vector file (any format GDAL/OGR reads).
    like : Field or Grid, optional
        The map whose CRS the geometries are returned in (none: the layer's own).
    layer : str or int, optional
        Layer name or index (default the first).
    what : str, optional
        What the file is, for error messages (e.g. a parameter name).

    Returns
    -------
    list of shapely.Polygon or shapely.MultiPolygon
        The non-empty polygons (at least one).

    Raises
    ------
    VectorReadError
        A feature is not a polygon, or the layer holds no polygon (and as
        :func:`read_geometries`).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import shapely
    >>> d = tempfile.TemporaryDirectory()
    >>> path = Path(d.name) / "area.geojson"
    >>> _ = path.write_text(shapely.to_geojson(shapely.box(0.0, 10.0, 10.0, 20.0)))
    >>> [g.area for g in read_polygons(path)]
    [100.0]
    >>> line = Path(d.name) / "line.geojson"
    >>> _ = line.write_text(shapely.to_geojson(shapely.LineString([(0, 0), (1, 1)])))
    >>> read_polygons(line, what="release")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    maplang.vector.VectorReadError: release: ...line.geojson holds a LineString; expected polygons
    >>> d.cleanup()
    """
    import shapely

    geoms = read_geometries(path, like, layer, what)
    for g in geoms:
        if shapely.get_type_id(g) not in (3, 6):  # Polygon, MultiPolygon
            raise VectorReadError(f"{what}: {path} holds a {g.geom_type}; expected polygons")
    geoms = [g for g in geoms if not g.is_empty]
    if not geoms:
        raise VectorReadError(f"{what}: {path} holds no polygon")
    return geoms


def rasterize_polygons(path, like: Field, value: float = 1.0, what="polygons") -> Field:
    """Scalar Field on ``like``'s grid: ``value`` in cells whose centre lies in a polygon of
    ``path``, 0 elsewhere. Polygons that miss the map raise.

    Parameters
    ----------
    path : str or os.PathLike
        Polygon layer (see :func:`read_polygons`), reprojected to the map's CRS if needed.
    like : Field or Grid
        The map whose grid the result is on.
    value : float, optional
        Cell value inside the polygons (default 1).
    what : str, optional
        What the file is, for error messages.

    Returns
    -------
    Field
        Scalar, no missing values.

    Raises
    ------
    VectorReadError
        No cell centre lies in a polygon (and as :func:`read_polygons`).

    Examples
    --------
    The box covers the centre of the upper-left cell only:

    >>> from maplang import Grid
    >>> import tempfile
    >>> from pathlib import Path
    >>> import shapely
    >>> d = tempfile.TemporaryDirectory()
    >>> path = Path(d.name) / "area.geojson"
    >>> _ = path.write_text(shapely.to_geojson(shapely.box(0.0, 10.0, 10.0, 20.0)))
    >>> grid = Grid.from_origin(0.0, 20.0, 10.0, (2, 2))
    >>> rasterize_polygons(path, grid, value=2.0).values.tolist()
    [[2.0, 0.0], [0.0, 0.0]]
    >>> d.cleanup()
    """
    from rasterio.features import rasterize

    grid = _grid_of(like)
    shapes = read_polygons(path, grid, what=what)
    arr = rasterize(
        [(g, 1) for g in shapes],
        out_shape=grid.shape,
        transform=grid.transform,
        fill=0,
        dtype="uint8",
    )
    if not arr.any():
        raise VectorReadError(f"{what}: the polygons of {path} do not overlap the map")
    return Field.from_numpy(arr * float(value), like=grid)


def read_polyline(path, layer=None, like=None, what="read_polyline"):
    """Vertices of the single (Multi)LineString of a vector layer.

    Returns ``(xy, crs)``: an (n, 2) float array (z/m dropped) in the map's CRS when ``like`` is
    given (reprojected if needed), and the layer's CRS string (or None). Several features, a
    non-line geometry or a MultiLineString whose parts do not join end to start raise.

    Parameters
    ----------
    path : str or os.PathLike
        Vector file with one line feature.
    layer : str or int, optional
        Layer name or index (default the first).
    like : Field or Grid, optional
        The map whose CRS the vertices are returned in.
    what : str, optional
        What the file is, for error messages.

    Returns
    -------
    xy : numpy.ndarray
        (n, 2) float64 vertices, x and y.
    crs : str or None
        The layer's CRS as GDAL reports it.

    Raises
    ------
    VectorReadError
        Not exactly one geometry, not a line, an empty line or a broken MultiLineString (and
        as :func:`read_geometries`).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import shapely
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = Path(d) / "path.geojson"
    ...     _ = path.write_text(shapely.to_geojson(shapely.LineString([(5, 15), (15, 15)])))
    ...     xy, crs = read_polyline(path)
    >>> xy.tolist(), crs  # GeoJSON is WGS 84 by definition
    ([[5.0, 15.0], [15.0, 15.0]], 'EPSG:4326')
    """
    import shapely

    geoms = read_geometries(path, like, layer, what)
    if len(geoms) != 1:
        raise VectorReadError(f"{what}: {path} has {len(geoms)} geometries; expected one line")
    g = geoms[0]
    if g.geom_type == "LineString":
        parts = [g]
    elif g.geom_type == "MultiLineString":
        parts = list(g.geoms)
    else:
        raise VectorReadError(f"{what}: {path} holds a {g.geom_type}; expected a LineString")
    parts = [shapely.get_coordinates(p) for p in parts if not p.is_empty]
    if not parts:
        raise VectorReadError(f"{what}: {path}: the line is empty")
    xy = parts[0]
    for i, p in enumerate(parts[1:], 1):
        if np.hypot(*(p[0] - xy[-1])) > 1e-9 * max(1.0, np.abs(xy).max()):
            raise VectorReadError(
                f"{what}: {path}: part {i} of the MultiLineString does not start where part "
                f"{i - 1} ends; give one continuous line"
            )
        xy = np.vstack([xy, p[1:]])
    import pyogrio

    crs = pyogrio.read_info(str(path), layer=layer).get("crs")
    return np.asarray(xy, dtype=np.float64), crs
