"""Interactive copies of the figures people explore: zoom and hover values, offline.

The spectra (Figs. 8, 16), the cascade colour maps (Figs. 14–15) and the 1× curves
(Figs. 12–13) are also drawn with plotly and embedded in ``report.html`` in place of their
PNG: the plotly.js library is written once into the file (no network, no companion file) and
each figure is a JSON spec rendered by it. The PNG, SVG and PDF files and the PDF document
stay the static matplotlib figures.

The interactive figure is made from the static one's artists, not from the data again: each
labelled line of each axes becomes a trace with the same x/y values (reference lines drawn
across an axes become lines across its view), a colour map (``pcolormesh``) a heatmap of the
same grid (log10 of the amplitude when the map's colour scale is logarithmic, with the value
itself in the hover text), the axes' positions, scales, limits and labels are kept. So what
one sees on hover is what the PNG shows, and the figure's CSV is the data of both.

plotly is imported here only, and only when a report is written.
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.transforms import Bbox

from mvtest.report.figures import FigureResult
from mvtest.report.style import DPI_FILE, run_layout

#: Figure ids (prefixes) drawn interactively.
INTERACTIVE_PREFIXES: tuple[str, ...] = (
    "fig08_noise_psd",
    "fig12_amplitude_",
    "fig13_amplitude_",
    "fig14_cascade_force_map_",
    "fig15_cascade_moment_map_",
    "fig16_compare_spectra",
    "fig_sweep_orders_",
    "fig_sweep_ladder_",
)

_DASH = {"-": "solid", "--": "dash", ":": "dot", "-.": "dashdot"}
_SYMBOL = {
    "o": "circle",
    "s": "square",
    "^": "triangle-up",
    "v": "triangle-down",
    "D": "diamond",
    "x": "x-thin",
    "+": "cross-thin",
}


def wants_interactive(fid: str) -> bool:
    """Whether figure ``fid`` gets an interactive copy in the HTML."""
    return fid.startswith(INTERACTIVE_PREFIXES)


def _hex(color: Any) -> str:
    from matplotlib.colors import to_hex

    return to_hex(color, keep_alpha=False)


def _axis_is_colorbar(ax: Any) -> bool:
    return getattr(ax, "_colorbar", None) is not None


def _line_trace(ln: Any, ax: Any, xa: str, ya: str) -> dict[str, Any] | None:
    from matplotlib.transforms import BlendedGenericTransform

    x = np.asarray(ln.get_xdata(), dtype=float)
    y = np.asarray(ln.get_ydata(), dtype=float)
    if x.size == 0:
        return None
    tr = ln.get_transform()
    if isinstance(tr, BlendedGenericTransform) or tr != ax.transData:
        # axhline / axvline: one coordinate in axes fraction -> the axes' view limits
        x0, x1 = ax.get_xlim()
        y0, y1 = ax.get_ylim()
        if np.allclose(x, x[0]) and set(np.round(y, 9)) <= {0.0, 1.0}:
            y = np.array([y0, y1])
            x = np.array([x[0], x[0]])
        elif np.allclose(y, y[0]) and set(np.round(x, 9)) <= {0.0, 1.0}:
            x = np.array([x0, x1])
            y = np.array([y[0], y[0]])
        else:
            return None
    label = str(ln.get_label())
    marker = ln.get_marker()
    has_marker = marker not in (None, "", "None", " ", "none")
    has_line = ln.get_linestyle() not in ("None", "", " ", "none")
    mode = "+".join(m for m, on in (("lines", has_line), ("markers", has_marker)) if on)
    color = _hex(ln.get_color())
    tr_: dict[str, Any] = {
        "type": "scatter",
        "x": x,
        "y": y,
        "mode": mode or "lines",
        "name": label if not label.startswith("_") else "",
        "showlegend": not label.startswith("_"),
        "xaxis": xa,
        "yaxis": ya,
        "line": {
            "color": color,
            "width": float(ln.get_linewidth()),
            "dash": _DASH.get(str(ln.get_linestyle()), "solid"),
        },
        "hovertemplate": "%{x:.5g}, %{y:.5g}<extra>%{fullData.name}</extra>",
    }
    if has_marker:
        tr_["marker"] = {
            "symbol": _SYMBOL.get(str(marker), "circle"),
            "size": float(ln.get_markersize()) + 2,
            "color": color,
        }
    return tr_


def _mesh_trace(mesh: Any, xa: str, ya: str, cb_x: float) -> dict[str, Any] | None:
    grid = getattr(mesh, "mvtest_grid", None)
    if grid is None:
        return None
    x, y, z = (np.asarray(a, dtype=float) for a in grid)
    from matplotlib.colors import LogNorm

    log = isinstance(mesh.norm, LogNorm)
    if log:
        floor = float(mesh.norm.vmin)
        zz = np.log10(np.maximum(z, floor))
    else:
        zz = z
    return {
        "type": "heatmap",
        "x": x,
        "y": y,
        "z": zz,
        "customdata": z,
        "colorscale": "Viridis",
        "zmin": float(np.log10(mesh.norm.vmin)) if log else float(mesh.norm.vmin),
        "zmax": float(np.log10(mesh.norm.vmax)) if log else float(mesh.norm.vmax),
        "xaxis": xa,
        "yaxis": ya,
        "colorbar": {"title": {"text": "log10 amplitude" if log else "amplitude"}, "x": cb_x},
        "hovertemplate": "f %{x:.4g} Hz, %{y:.5g} rpm: %{customdata:.4g}<extra></extra>",
        "name": "cascade",
        "showlegend": False,
    }


def plotly_figure(
    f: FigureResult, positions: Sequence[tuple[float, float, float, float]] | None = None
) -> dict[str, Any]:
    """The plotly figure (``{"data": [...], "layout": {...}}``) of a static report figure.

    Parameters
    ----------
    f : FigureResult
        A produced figure (``ok``), 2-D axes only (3-D axes are skipped).
    positions : sequence of (x0, y0, x1, y1), optional
        The figure's axes positions (figure fractions, ``fig.axes`` order) as laid out for its
        PNG (:attr:`mvtest.report.render.Rendered.axes_positions`). Without them the figure is
        laid out here, as its PNG was, unless it already is.

    Returns
    -------
    dict
        Traces and layout; arrays as numpy arrays (serialise with :func:`figure_json`).
    """
    fig = f.figure
    if positions is not None and len(positions) != len(fig.axes):
        raise ValueError(f"figure {f.id}: {len(positions)} axes positions for {len(fig.axes)} axes")
    if positions is None:  # not drawn in this process (--jobs > 1): lay it out as its PNG is
        run_layout(fig, DPI_FILE)
    _w, h = fig.get_size_inches()
    data: list[dict[str, Any]] = []
    layout: dict[str, Any] = {
        "title": {"text": html.escape(f.title), "font": {"size": 14}},
        "width": None,
        "height": int(round(h * 110)),
        "autosize": True,
        "margin": {"l": 60, "r": 20, "t": 40, "b": 50},
        "legend": {"orientation": "h", "y": -0.18, "font": {"size": 10}},
        "hovermode": "closest",
        "template": "plotly_white",
    }
    axes = [ax for ax in fig.axes if not _axis_is_colorbar(ax) and ax.name != "3d"]
    for k, ax in enumerate(axes, 1):
        xa, ya = ("x", "y") if k == 1 else (f"x{k}", f"y{k}")
        if positions is None:
            pos = ax.get_position()
        else:  # where the process that drew the PNG laid the axes out
            pos = Bbox(np.reshape(positions[fig.axes.index(ax)], (2, 2)))
        for key, lim, scale, label, dom in (
            ("xaxis", ax.get_xlim(), ax.get_xscale(), ax.get_xlabel(), (pos.x0, pos.x1)),
            ("yaxis", ax.get_ylim(), ax.get_yscale(), ax.get_ylabel(), (pos.y0, pos.y1)),
        ):
            name = key if k == 1 else f"{key}{k}"
            log = scale == "log"
            lo, hi = (float(v) for v in lim)
            rng = [np.log10(lo), np.log10(hi)] if log and lo > 0 else [lo, hi]
            other = ("y" if key == "xaxis" else "x") + ("" if k == 1 else str(k))
            layout[name] = {
                # 4 decimals: the same spec whichever process laid the figure out
                "domain": [round(max(0.0, float(dom[0])), 4), round(min(1.0, float(dom[1])), 4)],
                "type": "log" if log else "linear",
                "range": [float(v) for v in rng],
                "title": {"text": html.escape(label), "font": {"size": 11}},
                "anchor": other,
                "showgrid": True,
            }
        for ln in ax.get_lines():
            t = _line_trace(ln, ax, xa, ya)
            if t is not None:
                data.append(t)
        for coll in ax.collections:
            t = _mesh_trace(coll, xa, ya, cb_x=round(min(1.0, pos.x1 + 0.02), 4))
            if t is not None:
                data.insert(0, t)  # under the lines
        if ax.get_title() and len(axes) > 1:  # the panel titles (a), b) ...)
            layout.setdefault("annotations", []).append(
                {
                    "text": html.escape(ax.get_title()),
                    "xref": "paper",
                    "yref": "paper",
                    "x": round((pos.x0 + pos.x1) / 2, 4),
                    "y": round(min(1.0, pos.y1 + 0.01), 4),
                    "showarrow": False,
                    "xanchor": "center",
                    "yanchor": "bottom",
                    "font": {"size": 11},
                }
            )
    return {"data": data, "layout": layout}


def _typed(v: np.ndarray) -> dict[str, str]:
    """A numpy array as plotly.js's typed-array spec (base64 of little-endian values).

    1-D arrays (lines) as float64, exactly the static figure's values; 2-D ones (the cascade
    grid) as float32 (7 significant digits: the hover read-out; the CSV has the full values),
    which keeps a 70 × 800 map near 0.3 MB.
    """
    dt = "<f8" if v.ndim == 1 else "<f4"
    spec = {
        "dtype": "f8" if v.ndim == 1 else "f4",
        "bdata": base64.b64encode(np.ascontiguousarray(v, dtype=dt).tobytes()).decode("ascii"),
    }
    if v.ndim > 1:
        spec["shape"] = ", ".join(str(n) for n in v.shape)
    return spec


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return _typed(v.astype(float))
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.floating | float):
        return None if not np.isfinite(v) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    return v


def figure_json(spec: Mapping[str, Any]) -> str:
    """The figure spec as compact JSON, safe inside ``<script>`` (arrays: :func:`_typed`)."""
    text = json.dumps(_jsonable(dict(spec)), separators=(",", ":"), allow_nan=False)
    return text.replace("</", "<\\/")


def decode_array(spec: Any) -> np.ndarray:
    """The array of a typed-array spec (or a plain list) of :func:`figure_json`'s output."""
    if isinstance(spec, dict) and "bdata" in spec:
        a = np.frombuffer(base64.b64decode(spec["bdata"]), dtype="<" + spec["dtype"])
        if "shape" in spec:
            a = a.reshape([int(n) for n in spec["shape"].split(",")])
        return a.astype(float)
    return np.asarray(spec, dtype=float)


def build_interactive(
    figures: Sequence[FigureResult],
    positions: Mapping[str, Sequence[tuple[float, float, float, float]]] | None = None,
) -> dict[str, str]:
    """``{figure id: plotly JSON}`` for the produced figures :func:`wants_interactive`.

    Parameters
    ----------
    figures : sequence of FigureResult
        The report's figures.
    positions : mapping, optional
        ``{figure id: axes positions}`` as laid out for the PNGs
        (:attr:`mvtest.report.render.Rendered.axes_positions`): the figures drawn by other
        processes are then not laid out a second time here (a constrained layout is a good
        part of a figure's cost). Without them, call after the figures were drawn once in
        this process, or each is laid out here.
    """
    positions = positions or {}
    return {
        f.id: figure_json(plotly_figure(f, positions.get(f.id)))
        for f in figures
        if f.ok and f.figure is not None and wants_interactive(f.id)
    }


def plotly_js() -> str:
    """plotly.js, minified, as shipped in the ``plotly`` package (offline, ~4.6 MB)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


_RENDER_JS = """
(function(){function draw(){if(!window.Plotly)return;
document.querySelectorAll('div.mvtest-plotly').forEach(function(el){
if(el.dataset.drawn)return;var s=document.getElementById(el.id+'-spec');
var spec=JSON.parse(s.textContent);el.dataset.drawn='1';
Plotly.newPlot(el,spec.data,spec.layout,{responsive:true,displaylogo:false,
toImageButtonOptions:{format:'png'}});});}
if(document.readyState==='loading'){document.addEventListener('DOMContentLoaded',draw);}
else{draw();}})();
"""


class PlotlyEmbedder:
    """Writes each interactive figure into the HTML; plotly.js once, with the first one.

    Parameters
    ----------
    specs : mapping
        ``{figure id: plotly JSON}`` (:func:`build_interactive`).
    """

    def __init__(self, specs: Mapping[str, str] | None) -> None:
        self.specs = dict(specs or {})
        self._js_written = False

    def __contains__(self, fid: str) -> bool:
        return fid in self.specs

    def media(self, fid: str, alt: str, png_b64: str) -> str:
        """The figure's HTML: the plotly div (and its spec), the PNG for readers without JS."""
        parts = []
        if not self._js_written:
            parts.append(f"<script>{plotly_js()}</script>")
            self._js_written = True
        div = f"plotly-{fid}"
        parts.append(
            f'<div class="mvtest-plotly" id="{div}" style="width:100%"></div>'
            f'<script type="application/json" id="{div}-spec">{self.specs[fid]}</script>'
            f"<script>{_RENDER_JS}</script>"
            f'<noscript><img alt="{alt}" src="data:image/png;base64,{png_b64}"></noscript>'
        )
        return "".join(parts)
