"""Figures a hazard report shows: maps over a hillshade, histograms, CDFs, scatters, curves.

Every function returns a :class:`matplotlib.figure.Figure` and, given ``path=``, also saves
it as PNG (``dpi`` 150 unless told). Figures are built with the object API
(``matplotlib.figure.Figure``, not ``pyplot``), so nothing depends on a display or on pyplot's
global state: it works headless (Agg canvas), in worker processes and in notebooks (a Figure
displays itself there).

* :func:`map_figure` — a Field over the hillshade of a DEM, colour bar with units, scale bar,
  north arrow, axes in map units with the CRS named; options for diverging data (DoD),
  categories (confusion maps), an outline (footprint), the release area, zone outlines and
  labelled points (R, D).
* :func:`histogram` — histogram (density) with a fitted normal; :func:`cdf` — empirical CDF
  with the fitted normal's CDF (Monte Carlo outputs, thesis Table 4.3 style).
* :func:`scatter` — two sampled parameters (or outputs) against each other.
* :func:`curves` — y(x) lines (profiles along a path), :func:`roc_figure` — a ROC curve.
* :func:`hillshade` — the shaded-relief array under the maps; :func:`save` — write a PNG.

Values may be given as Fields (defined cells are used), NumPy arrays or sequences; NaN is
dropped from statistics.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib import colors
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .atomic import atomic_path
from .field import Field

__all__ = [
    "cdf",
    "curves",
    "hillshade",
    "histogram",
    "map_figure",
    "roc_figure",
    "save",
    "scatter",
]


def _new_figure(figsize) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)  # headless canvas; savefig and tests work without a display
    return fig


def save(fig: Figure, path, dpi: int = 150) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically (``.png`` added when there is no suffix).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to write.
    path : str or os.PathLike
        Target file; its suffix picks the format (``.png`` when it has none); the folder is
        created if missing.
    dpi : int, optional
        Resolution (default 150).

    Returns
    -------
    pathlib.Path
        The path written (with the added suffix).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> fig = roc_figure([0.0, 1.0], [0.0, 1.0])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     out = save(fig, Path(d) / "roc", dpi=50)
    ...     out.name, out.read_bytes()[1:4]
    ('roc.png', b'PNG')
    """
    path = Path(path)
    if path.suffix == "":
        path = path.with_suffix(".png")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    return path


def _finish(fig: Figure, path, dpi: int) -> Figure:
    if path is not None:
        save(fig, path, dpi)
    return fig


def _values(x, name: str) -> np.ndarray:
    """1-D float array of the finite values of a Field / array / sequence."""
    if isinstance(x, Field):
        if not x.scale.is_float and x.scale.value not in ("nominal", "ordinal"):
            raise TypeError(f"{name}: a {x.scale} Field has no values to plot as numbers")
        arr = x.to_numpy(mv=np.nan).astype(np.float64)
    else:
        arr = np.asarray(x, dtype=np.float64)
    arr = arr.ravel()
    return arr[np.isfinite(arr)]


# ---------------------------------------------------------------------------------------------
# maps
# ---------------------------------------------------------------------------------------------
def hillshade(dem, cellsize: float | None = None, azimuth: float = 315.0, altitude: float = 45.0):
    """Shaded relief in [0, 1] of a DEM (Field or 2-D array; MV/NaN -> NaN).

    Lambertian illumination from ``azimuth`` (degrees clockwise from north) and ``altitude``
    (degrees above the horizon), slopes from central differences (``numpy.gradient``) with
    the cell size (taken from the Field's grid, or ``cellsize``, default 1). This is a display
    aid, not the terrain operator PCRaster calls ``hillshade``.

    With unit normal ``n = (-dz/dx, -dz/dy, 1) / sqrt(1 + (dz/dx)^2 + (dz/dy)^2)`` (y north) and
    light direction ``l = (sin az cos alt, cos az cos alt, sin alt)``, the shade is
    ``clip(n . l, 0, 1)``. Missing
    cells take their nearest defined neighbour's elevation for the gradients (so the data
    edge is not shaded as a cliff) and are NaN in the result.

    Parameters
    ----------
    dem : Field or array_like
        Elevation (m), 2-D.
    cellsize : float, optional
        Cell size (m) in both directions; default the Field's grid cell size, or 1 for an
        array.
    azimuth : float, optional
        Direction of the light, degrees clockwise from north (default 315, north-west).
    altitude : float, optional
        Elevation of the light above the horizon, degrees (default 45).

    Returns
    -------
    numpy.ndarray
        float64 shade in [0, 1], NaN where ``dem`` is missing.

    Raises
    ------
    ValueError
        ``dem`` is not 2-D.

    Examples
    --------
    A flat DEM is lit at sin(altitude):

    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> dem = Field.from_numpy(np.array([[5.0, 5.0], [5.0, np.nan]]),
    ...                        like=Grid.from_origin(0.0, 20.0, 10.0, (2, 2)))
    >>> np.round(hillshade(dem), 4).tolist()
    [[0.7071, 0.7071], [0.7071, nan]]
    """
    if isinstance(dem, Field):
        z = dem.to_numpy(mv=np.nan).astype(np.float64)
        dx = dem.grid.cellsize_x if cellsize is None else cellsize
        dy = dem.grid.cellsize_y if cellsize is None else cellsize
    else:
        z = np.asarray(dem, dtype=np.float64)
        dx = dy = 1.0 if cellsize is None else cellsize
    if z.ndim != 2:
        raise ValueError(f"hillshade: DEM must be 2-D, got shape {z.shape}")
    missing = np.isnan(z)
    if missing.all():
        return np.full(z.shape, np.nan)
    zf = z
    if missing.any():  # nearest defined value, so the map edge is not shaded as a cliff
        from scipy.ndimage import distance_transform_edt

        idx = distance_transform_edt(missing, return_distances=False, return_indices=True)
        zf = z[tuple(idx)]
    dzdy, dzdx = np.gradient(zf, dy, dx)  # rows go south: d/drow = -d/dy
    nx, ny, nz = -dzdx, dzdy, np.ones_like(zf)
    norm = np.sqrt(nx * nx + ny * ny + 1.0)
    az, alt = math.radians(azimuth), math.radians(altitude)
    lx, ly, lz = math.sin(az) * math.cos(alt), math.cos(az) * math.cos(alt), math.sin(alt)
    shade = np.clip((nx * lx + ny * ly + nz * lz) / norm, 0.0, 1.0)
    shade[missing] = np.nan
    return shade


def _nice_length(span: float) -> float:
    """The 1-2-5 length (x 10^k) nearest, in ratio, to a fifth of ``span``."""
    target = span / 5.0
    if not target > 0:
        return 1.0
    p = 10 ** math.floor(math.log10(target))
    return min((m * p for m in (1, 2, 5, 10)), key=lambda c: abs(math.log(c / target)))


def _unit_name(grid) -> str:
    if grid.crs is None:
        return "m"  # maplang's models work in metres; a CRS-less grid is taken as metric
    try:
        unit = grid.crs.axis_info[0].unit_name
    except (IndexError, AttributeError):
        return "map units"
    return {"metre": "m", "meter": "m", "degree": "deg"}.get(unit, unit)


def _scalebar(ax, grid, unit: str) -> None:
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    w, _s, e, _n = grid.bounds
    length = _nice_length(e - w)
    label = f"{length / 1000:g} km" if unit == "m" and length >= 1000 else f"{length:g} {unit}"
    bar = AnchoredSizeBar(
        ax.transData,
        length,
        label,
        "lower right",
        pad=0.4,
        sep=4,
        color="black",
        frameon=True,
        size_vertical=(e - w) / 150,
    )
    bar.patch.set_alpha(0.7)
    ax.add_artist(bar)


def _crs_label(grid) -> str:
    """'EPSG:32643 WGS 84 / UTM zone 43N' (or the CRS name; 'no CRS' without one)."""
    if grid.crs is None:
        return "no CRS"
    epsg = grid.crs.to_epsg()
    return f"EPSG:{epsg} {grid.crs.name}" if epsg else grid.crs.name


def _north_arrow(ax) -> None:
    """An upward arrow labelled N in the upper-left corner (maps are north-up: y grows north)."""
    ax.annotate(
        "N",
        xy=(0.06, 0.95),
        xytext=(0.06, 0.80),
        xycoords="axes fraction",
        ha="center",
        va="center",
        fontsize=11,
        fontweight="bold",
        arrowprops=dict(facecolor="white", edgecolor="black", width=4, headwidth=11, headlength=9),
        bbox=dict(boxstyle="round,pad=0.2", fc="white", alpha=0.7, lw=0),
    )


def map_figure(
    field: Field,
    dem: Field | None = None,
    *,
    title: str | None = None,
    label: str | None = None,
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    diverging: bool = False,
    transparent: float | None = None,
    categories: dict | None = None,
    outline: Field | None = None,
    outline_label: str | None = None,
    scalebar: bool = True,
    north_arrow: bool = True,
    release: Field | None = None,
    zones: Field | None = None,
    zone_names: dict | None = None,
    points: dict | None = None,
    figsize=(6.4, 6.4),
    path=None,
    dpi: int = 150,
) -> Figure:
    """Map of ``field`` drawn over the hillshade of ``dem`` (same grid), axes in map units.

    label: colour-bar label (quantity and unit). diverging: symmetric limits about 0 and a
    blue-white-red map (DoD: erosion blue, deposition red). transparent: cells with
    ``|value| <= transparent`` are not drawn (e.g. 0 for "no material"). categories:
    ``{value: (name, colour)}`` for nominal maps (legend instead of colour bar). outline: a
    boolean Field whose true area is outlined in black (e.g. the observed footprint). MV
    cells are left transparent. A scale bar (1-2-5 length, about a fifth of the width) sits
    at the lower right and a north arrow at the upper left (maps are north-up, y grows north);
    the axis labels name the CRS. release: thickness Field, its area (> 0) outlined in blue;
    zones: nominal Field whose zone boundaries are drawn as dashed lines (``zone_names``
    ``{code: name}`` labels them in the legend); points: ``{name: (x, y)}`` in map
    coordinates, drawn as labelled markers.

    Parameters
    ----------
    field : Field
        The map to draw (MV cells transparent).
    dem : Field, optional
        Elevation on the same grid; its :func:`hillshade` is drawn underneath.
    title : str, optional
        Axes title.
    label : str, optional
        Colour-bar label (quantity and unit).
    cmap : str, optional
        Matplotlib colour map (default ``"viridis"``; ignored with ``diverging`` or
        ``categories``).
    vmin, vmax : float, optional
        Colour limits (default the data range).
    diverging : bool, optional
        Symmetric limits about 0 and a blue-white-red map.
    transparent : float, optional
        Cells with ``|value| <= transparent`` are not drawn.
    categories : dict, optional
        ``{value: (name, colour)}``: categorical colours and a legend.
    outline : Field, optional
        Boolean Field whose true area is outlined in black.
    outline_label : str, optional
        Legend entry of the outline.
    scalebar : bool, optional
        Draw the scale bar (default True).
    north_arrow : bool, optional
        Draw the north arrow (default True).
    release : Field, optional
        Release thickness; its area (> 0) is outlined in blue.
    zones : Field, optional
        Nominal zones; boundaries drawn dashed.
    zone_names : dict, optional
        ``{code: name}`` legend labels of the zones.
    points : dict, optional
        ``{name: (x, y)}`` labelled markers in map coordinates.
    figsize : tuple of float, optional
        Figure size in inches.
    path : str or os.PathLike, optional
        Also save the figure there as PNG (:func:`save`).
    dpi : int, optional
        Resolution of the saved PNG (default 150).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (on a headless Agg canvas).

    Raises
    ------
    TypeError
        ``field`` is not a Field.

    Examples
    --------
    >>> import numpy as np
    >>> from maplang import Field, Grid
    >>> dem = Field.from_numpy(np.array([[5.0, 4.0], [3.0, np.nan]]),
    ...                        like=Grid.from_origin(0.0, 20.0, 10.0, (2, 2)))
    >>> fig = map_figure(dem, dem, label="elevation (m)")
    >>> len(fig.axes)  # the map and its colour bar
    2
    """
    if not isinstance(field, Field):
        raise TypeError(f"map_figure: field must be a Field, got {type(field).__name__}")
    g = field.grid
    for name, other in (("dem", dem), ("outline", outline), ("release", release), ("zones", zones)):
        if other is not None:
            g.check_same(other.grid, f"map_figure: field and {name}")
    w, s, e, n = g.bounds
    extent = (w, e, s, n)
    fig = _new_figure(figsize)
    ax = fig.add_subplot()
    if dem is not None:
        # vmin below 0: shaded slopes stay mid-grey, so data drawn over them stay readable
        ax.imshow(
            hillshade(dem), cmap="gray", vmin=-0.6, vmax=1, extent=extent, interpolation="nearest"
        )
    data = field.to_numpy(mv=np.nan).astype(np.float64)
    hide = np.isnan(data)
    if transparent is not None:
        hide |= np.abs(np.nan_to_num(data)) <= transparent
    shown = np.ma.masked_array(data, mask=hide)
    alpha = 0.75 if dem is not None else 1.0
    if categories:
        keys = sorted(categories)
        cm = colors.ListedColormap([categories[k][1] for k in keys])
        bounds = np.concatenate([[keys[0] - 0.5], np.asarray(keys, float) + 0.5])
        norm = colors.BoundaryNorm(bounds, cm.N)
        ax.imshow(shown, cmap=cm, norm=norm, extent=extent, alpha=alpha, interpolation="nearest")
        handles = [Patch(facecolor=categories[k][1], label=categories[k][0]) for k in keys]
        ax.add_artist(
            ax.legend(handles=handles, loc="upper left", framealpha=0.8, fontsize="small")
        )
    else:
        vals = data[~hide]
        lo = vmin if vmin is not None else (float(vals.min()) if vals.size else 0.0)
        hi = vmax if vmax is not None else (float(vals.max()) if vals.size else 1.0)
        if diverging:
            m = max(abs(lo), abs(hi)) or 1.0
            lo, hi = -m, m
            cmap = "RdBu_r" if cmap == "viridis" else cmap
        if hi <= lo:
            hi = lo + 1.0
        im = ax.imshow(
            shown, cmap=cmap, vmin=lo, vmax=hi, extent=extent, alpha=alpha, interpolation="nearest"
        )
        cb = fig.colorbar(im, ax=ax, shrink=0.8)
        if label:
            cb.set_label(label)
    xs, ys = g.xcoords(), g.ycoords()
    handles = []
    if outline is not None:
        o = (outline.values == 1).astype(float)
        ax.contour(xs, ys, o, levels=[0.5], colors="black", linewidths=1.2)
        if outline_label:
            handles.append(Line2D([], [], color="black", lw=1.2, label=outline_label))
    if zones is not None:
        z = zones.to_numpy(mv=0).astype(np.int64)
        palette = ("tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:cyan")
        for i, code in enumerate(c for c in np.unique(z) if c != 0):
            colour = palette[i % len(palette)]
            ax.contour(
                xs,
                ys,
                (z == code).astype(float),
                levels=[0.5],
                colors=colour,
                linewidths=1.0,
                linestyles="dashed",
            )
            name = (zone_names or {}).get(int(code), f"zone {code}")
            handles.append(Line2D([], [], color=colour, lw=1.0, ls="--", label=name))
    if release is not None:
        r = (release.to_numpy(mv=0.0) > 0).astype(float)
        ax.contour(xs, ys, r, levels=[0.5], colors="tab:blue", linewidths=1.4)
        handles.append(Line2D([], [], color="tab:blue", lw=1.4, label="release"))
    for name, (px, py) in (points or {}).items():
        ax.plot([px], [py], marker="o", ms=6, mfc="white", mec="black", mew=1.5, ls="none")
        ax.annotate(
            name,
            (px, py),
            xytext=(4, 4),
            textcoords="offset points",
            fontweight="bold",
            fontsize=10,
            bbox=dict(boxstyle="round,pad=0.15", fc="white", alpha=0.75, lw=0),
        )
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize="small", framealpha=0.8)
    unit = _unit_name(g)
    ax.set_xlim(w, e)
    ax.set_ylim(s, n)
    ax.set_aspect("equal")
    ax.set_xlabel(f"easting x ({unit}), {_crs_label(g)}")
    ax.set_ylabel(f"northing y ({unit})")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.tick_params(axis="x", labelrotation=30)
    if scalebar:
        _scalebar(ax, g, unit)
    if north_arrow:
        _north_arrow(ax)
    if title:
        ax.set_title(title)
    return _finish(fig, path, dpi)


# ---------------------------------------------------------------------------------------------
# distributions
# ---------------------------------------------------------------------------------------------
def _normal_fit(v: np.ndarray):
    return float(v.mean()), float(v.std())


def histogram(
    values,
    *,
    bins="auto",
    fit_normal: bool = True,
    xlabel: str | None = None,
    title: str | None = None,
    figsize=(6.0, 4.0),
    path=None,
    dpi: int = 150,
) -> Figure:
    """Density histogram of ``values`` with the fitted normal N(mean, std) over it.

    The fit is the maximum-likelihood one (sample mean, population std); the legend gives
    n, mean and std. ValueError when there is no finite value.

    Parameters
    ----------
    values : Field or array_like
        The sample; NaN and MV are dropped.
    bins : int, sequence or str, optional
        As :meth:`matplotlib.axes.Axes.hist` (default ``"auto"``).
    fit_normal : bool, optional
        Draw the fitted normal density (default True; needs two values and a nonzero std).
    xlabel : str, optional
        x-axis label (quantity and unit).
    title : str, optional
        Axes title.
    figsize : tuple of float, optional
        Figure size in inches.
    path : str or os.PathLike, optional
        Also save the figure there as PNG (:func:`save`).
    dpi : int, optional
        Resolution of the saved PNG (default 150).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (on a headless Agg canvas).

    Raises
    ------
    ValueError
        No finite value.
    TypeError
        A boolean, directional or ldd Field.

    Examples
    --------
    >>> import numpy as np
    >>> fig = histogram([1.0, 2.0, 3.0, np.nan])
    >>> [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    ['n = 3', 'normal: mean 2, sd 0.8165']
    """
    v = _values(values, "histogram")
    if v.size == 0:
        raise ValueError("histogram: no finite values to plot")
    fig = _new_figure(figsize)
    ax = fig.add_subplot()
    try:
        ax.hist(v, bins=bins, density=True, color="0.7", edgecolor="0.3", label=f"n = {v.size}")
    except ValueError:  # a range near round-off (e.g. mass errors of 1e-16) fits no bins
        ax.clear()
        ax.hist(v, bins=1, color="0.7", edgecolor="0.3", label=f"n = {v.size}")
    if fit_normal and v.size > 1:
        mu, sd = _normal_fit(v)
        if sd > 0:
            x = np.linspace(min(v.min(), mu - 4 * sd), max(v.max(), mu + 4 * sd), 300)
            pdf = np.exp(-0.5 * ((x - mu) / sd) ** 2) / (sd * math.sqrt(2 * math.pi))
            ax.plot(x, pdf, "r-", lw=1.5, label=f"normal: mean {mu:.4g}, sd {sd:.4g}")
    ax.set_ylabel("probability density")
    if xlabel:
        ax.set_xlabel(xlabel)
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small")
    return _finish(fig, path, dpi)


def cdf(
    values,
    *,
    fit_normal: bool = True,
    xlabel: str | None = None,
    title: str | None = None,
    figsize=(6.0, 4.0),
    path=None,
    dpi: int = 150,
) -> Figure:
    """Empirical CDF of ``values`` (step at each value, F = i/n) and the fitted normal's CDF.

    Parameters
    ----------
    values : Field or array_like
        The sample; NaN and MV are dropped.
    fit_normal : bool, optional
        Draw the CDF of the fitted normal (sample mean, population std; default True).
    xlabel : str, optional
        x-axis label (quantity and unit).
    title : str, optional
        Axes title.
    figsize : tuple of float, optional
        Figure size in inches.
    path : str or os.PathLike, optional
        Also save the figure there as PNG (:func:`save`).
    dpi : int, optional
        Resolution of the saved PNG (default 150).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (on a headless Agg canvas).

    Raises
    ------
    ValueError
        No finite value.

    Examples
    --------
    >>> fig = cdf([3.0, 1.0, 2.0])
    >>> fig.axes[0].lines[0].get_ydata().tolist()  # F = i/n at the sorted values
    [0.3333333333333333, 0.6666666666666666, 1.0]
    """
    from scipy.special import ndtr

    v = np.sort(_values(values, "cdf"))
    if v.size == 0:
        raise ValueError("cdf: no finite values to plot")
    fig = _new_figure(figsize)
    ax = fig.add_subplot()
    f = np.arange(1, v.size + 1) / v.size
    ax.step(v, f, where="post", color="k", label=f"empirical (n = {v.size})")
    if fit_normal and v.size > 1:
        mu, sd = _normal_fit(v)
        if sd > 0:
            x = np.linspace(min(v[0], mu - 4 * sd), max(v[-1], mu + 4 * sd), 300)
            ax.plot(
                x, ndtr((x - mu) / sd), "r-", lw=1.2, label=f"normal: mean {mu:.4g}, sd {sd:.4g}"
            )
    ax.set_ylim(0, 1.02)
    ax.set_ylabel("cumulative probability")
    if xlabel:
        ax.set_xlabel(xlabel)
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small", loc="lower right")
    return _finish(fig, path, dpi)


def scatter(
    x,
    y,
    *,
    xlabel: str | None = None,
    ylabel: str | None = None,
    title: str | None = None,
    c=None,
    clabel: str | None = None,
    figsize=(5.5, 4.5),
    path=None,
    dpi: int = 150,
) -> Figure:
    """Scatter of two equally long samples (e.g. two Monte Carlo parameters), optional colour.

    Pairs with a NaN in either are dropped; the title line gives Pearson's r of the rest.

    Parameters
    ----------
    x, y : array_like
        The paired samples (same number of values).
    xlabel, ylabel : str, optional
        Axis labels.
    title : str, optional
        First title line (the second gives n and r).
    c : array_like, optional
        A third variable as marker colour (pairs where it is NaN are dropped too).
    clabel : str, optional
        Colour-bar label of ``c``.
    figsize : tuple of float, optional
        Figure size in inches.
    path : str or os.PathLike, optional
        Also save the figure there as PNG (:func:`save`).
    dpi : int, optional
        Resolution of the saved PNG (default 150).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (on a headless Agg canvas).

    Raises
    ------
    ValueError
        ``x``, ``y`` (or ``c``) differ in length.

    Examples
    --------
    >>> import numpy as np
    >>> scatter([1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 6.0, np.nan]).axes[0].get_title()
    'n = 3, r = 1.000'
    """
    xa = np.asarray(x, dtype=np.float64).ravel()
    ya = np.asarray(y, dtype=np.float64).ravel()
    if xa.shape != ya.shape:
        raise ValueError(f"scatter: x has {xa.size} values and y {ya.size}; they must pair up")
    ok = np.isfinite(xa) & np.isfinite(ya)
    ca = None
    if c is not None:
        ca = np.asarray(c, dtype=np.float64).ravel()
        if ca.shape != xa.shape:
            raise ValueError(f"scatter: c has {ca.size} values for {xa.size} points")
        ok &= np.isfinite(ca)
        ca = ca[ok]
    xa, ya = xa[ok], ya[ok]
    fig = _new_figure(figsize)
    ax = fig.add_subplot()
    sc = ax.scatter(
        xa,
        ya,
        c=ca,
        s=10,
        cmap="viridis" if ca is not None else None,
        color=None if ca is not None else "k",
        alpha=0.7,
    )
    if ca is not None:
        cb = fig.colorbar(sc, ax=ax)
        if clabel:
            cb.set_label(clabel)
    r = np.corrcoef(xa, ya)[0, 1] if xa.size > 2 and xa.std() > 0 and ya.std() > 0 else math.nan
    head = f"n = {xa.size}, r = {r:.3f}"
    ax.set_title(f"{title}\n{head}" if title else head, fontsize="medium")
    if xlabel:
        ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    return _finish(fig, path, dpi)


# ---------------------------------------------------------------------------------------------
# curves
# ---------------------------------------------------------------------------------------------
def curves(
    x,
    ys: dict,
    *,
    xlabel: str | None = None,
    ylabel: str | None = None,
    title: str | None = None,
    hlines: dict | None = None,
    vlines: dict | None = None,
    figsize=(7.0, 4.0),
    path=None,
    dpi: int = 150,
) -> Figure:
    """Lines ``ys[name](x)`` on one axes, e.g. thickness and velocity along a path.

    hlines / vlines: ``{label: value}`` dashed reference lines (a threshold, the runout point).

    Parameters
    ----------
    x : array_like
        Abscissa shared by all lines (e.g. distance along the path, m).
    ys : dict
        ``{name: y}``, each ``y`` of ``x``'s shape; the names label the legend.
    xlabel, ylabel : str, optional
        Axis labels.
    title : str, optional
        Axes title.
    hlines, vlines : dict, optional
        ``{label: value}`` horizontal / vertical reference lines (non-finite ones skipped).
    figsize : tuple of float, optional
        Figure size in inches.
    path : str or os.PathLike, optional
        Also save the figure there as PNG (:func:`save`).
    dpi : int, optional
        Resolution of the saved PNG (default 150).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (on a headless Agg canvas).

    Raises
    ------
    ValueError
        A ``y`` does not have ``x``'s shape.

    Examples
    --------
    >>> fig = curves([0.0, 1.0, 2.0], {"h (m)": [0.0, 1.0, 0.0]}, hlines={"threshold": 0.5})
    >>> [line.get_label() for line in fig.axes[0].lines]
    ['h (m)', 'threshold']
    """
    xa = np.asarray(x, dtype=np.float64)
    fig = _new_figure(figsize)
    ax = fig.add_subplot()
    for name, y in ys.items():
        ya = np.asarray(y, dtype=np.float64)
        if ya.shape != xa.shape:
            raise ValueError(f"curves: {name!r} has shape {ya.shape}, x has {xa.shape}")
        ax.plot(xa, ya, lw=1.4, label=name)
    for name, v in (hlines or {}).items():
        ax.axhline(v, ls="--", lw=1, color="0.4", label=name)
    styles = (":", "-.", (0, (5, 2)), (0, (1, 3)))
    for i, (name, v) in enumerate((vlines or {}).items()):
        if np.isfinite(v):
            ax.axvline(v, ls=styles[i % 4], lw=1.2, color="k", label=name)
    if xlabel:
        ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return _finish(fig, path, dpi)


def roc_figure(
    fpr,
    tpr,
    auc: float | None = None,
    *,
    title: str | None = None,
    figsize=(4.8, 4.8),
    path=None,
    dpi: int = 150,
) -> Figure:
    """ROC curve (true- against false-positive rate) with the no-skill diagonal.

    Parameters
    ----------
    fpr, tpr : array_like
        False- and true-positive rates (same length, in [0, 1]).
    auc : float, optional
        Area under the curve, shown in the legend.
    title : str, optional
        Axes title.
    figsize : tuple of float, optional
        Figure size in inches.
    path : str or os.PathLike, optional
        Also save the figure there as PNG (:func:`save`).
    dpi : int, optional
        Resolution of the saved PNG (default 150).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (on a headless Agg canvas).

    Examples
    --------
    >>> fig = roc_figure([0.0, 0.5, 1.0], [0.0, 0.8, 1.0], auc=0.65)
    >>> [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    ['ROC, AUC = 0.650', 'no skill']
    """
    fig = _new_figure(figsize)
    ax = fig.add_subplot()
    lab = "ROC" if auc is None else f"ROC, AUC = {auc:.3f}"
    ax.plot(fpr, tpr, "b-", lw=1.5, label=lab)
    ax.plot([0, 1], [0, 1], ls="--", color="0.5", lw=1, label="no skill")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("false-positive rate")
    ax.set_ylabel("true-positive rate")
    if title:
        ax.set_title(title)
    ax.legend(loc="lower right", fontsize="small")
    return _finish(fig, path, dpi)
