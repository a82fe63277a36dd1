"""matplotlib for the figures and reports: figures on the Agg canvas, written atomically.

Figures are ``matplotlib.figure.Figure`` objects on a ``FigureCanvasAgg`` of their own, built
without pyplot: no backend is selected, no display is needed, no figure is registered with a
figure manager (so none has to be closed) and pyplot's import is spared. matplotlib itself is
imported on the first figure, not with this module. :func:`pyplot` gives the few pyplot names
the figures use, with pyplot's signatures.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from ._io import atomic_path


class _Pyplot:
    """``figure``, ``subplots``, ``Line2D``, ``Rectangle``, ``Normalize``, ``get_cmap`` and
    ``close`` as pyplot has them, drawing on figures that pyplot does not manage."""

    @staticmethod
    def figure(**kwargs: Any) -> Any:
        """A ``Figure(**kwargs)`` (figsize, layout, ...) on its own Agg canvas."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(**kwargs)
        FigureCanvasAgg(fig)
        return fig

    def subplots(self, nrows: int = 1, ncols: int = 1, *, sharex: Any = False,
                 sharey: Any = False, squeeze: bool = True, width_ratios: Any = None,
                 height_ratios: Any = None, subplot_kw: Any = None, gridspec_kw: Any = None,
                 **fig_kw: Any) -> tuple[Any, Any]:
        """(figure, axes) as ``pyplot.subplots`` returns them."""
        fig = self.figure(**fig_kw)
        axes = fig.subplots(nrows, ncols, sharex=sharex, sharey=sharey, squeeze=squeeze,
                            width_ratios=width_ratios, height_ratios=height_ratios,
                            subplot_kw=subplot_kw, gridspec_kw=gridspec_kw)
        return fig, axes

    @property
    def Line2D(self) -> Any:  # noqa: N802 (pyplot's name)
        from matplotlib.lines import Line2D

        return Line2D

    @property
    def Rectangle(self) -> Any:  # noqa: N802 (pyplot's name)
        from matplotlib.patches import Rectangle

        return Rectangle

    @property
    def Normalize(self) -> Any:  # noqa: N802 (pyplot's name)
        from matplotlib.colors import Normalize

        return Normalize

    @staticmethod
    def get_cmap(name: str) -> Any:
        import matplotlib

        return matplotlib.colormaps[name]

    @staticmethod
    def close(fig: Any = "all") -> None:
        """Nothing to release for these figures; pyplot's own, if it is in use, are closed."""
        plt = sys.modules.get("matplotlib.pyplot")
        if plt is not None:
            plt.close(fig)


_PYPLOT = _Pyplot()


def pyplot() -> _Pyplot:
    """The pyplot functions the figures use, on unmanaged Agg figures (no display needed)."""
    return _PYPLOT


#: zlib level of the PNGs written: the pixels of the default level (6) in about half its time
#: (a quarter of a paper figure's drawing went to level 6), files 5-15 % larger.
PNG_COMPRESS_LEVEL = 1


def savefig_options(fmt: str) -> dict[str, Any]:
    """The keyword arguments of ``Figure.savefig`` for format ``fmt`` ("png", "pdf", ...)."""
    if fmt.lower().lstrip(".") == "png":
        return {"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}}
    return {}


def save_figure(fig: Any, path: Path, dpi: int) -> Path:
    """Write ``fig`` to ``path`` (format from its suffix) atomically at ``dpi``, at the figure's
    own size.

    Figures lay themselves out: fixed margins (one draw, the paper's figures) or
    ``layout="constrained"`` (a layout pass, then the draw). Nothing is cropped afterwards
    (``bbox_inches="tight"`` would draw every figure once more).
    """
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, **savefig_options(Path(path).suffix))
    if "matplotlib.pyplot" in sys.modules:  # a figure pyplot made: release it
        sys.modules["matplotlib.pyplot"].close(fig)
    return path
