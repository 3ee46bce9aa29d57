"""The design pages the API serves, drawn by the engine from a stored design.

:class:`DesignPages` is what ``modsynth serve`` hands to :func:`service.app.create_app`
(the service does not import the engine; it calls this object through
:class:`service.views.PagesRenderer`).  A finished design never changes, so its
evaluation (:func:`engine.export.review.review_design`) and PNGs are cached per
``cache_key``; a running design's are not (pass ``cache_key=None``).
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any, Callable, Hashable, Mapping, Optional

from modsynth.engine.export import plots, viewer
from modsynth.engine.export.review import Review, review_design


class _Lru:
    """A small thread-safe LRU of computed values."""

    def __init__(self, size: int):
        self.size, self.items, self.lock = size, OrderedDict(), threading.Lock()

    def get(self, key: Optional[Hashable], make: Callable[[], Any]) -> Any:
        if key is None:
            return make()
        with self.lock:
            if key in self.items:
                self.items.move_to_end(key)
                return self.items[key]
        value = make()
        with self.lock:
            self.items[key] = value
            while len(self.items) > self.size:
                self.items.popitem(last=False)
        return value


class DesignPages:
    """Viewer pages, plots and viewer scripts of stored designs.

    Every method takes the design as stored: spec (dict), result (``result.json`` or
    None), artifacts (file name -> text; ``robot.urdf`` and ``paths.json`` are used).
    """

    plot_names = plots.NAMES

    def __init__(self, reviews: int = 8, pngs: int = 32):
        self._reviews, self._pngs, self._files = _Lru(reviews), _Lru(pngs), _Lru(2)

    def _review(self, spec: dict, result: Optional[dict], artifacts: Mapping[str, str],
                cache_key: Optional[Hashable]) -> Review:
        return self._reviews.get(cache_key, lambda: review_design(spec, result, artifacts))

    def viewer_html(self, spec: dict, result: Optional[dict], artifacts: Mapping[str, str], status: str,
                    script_base: str, cache_key: Optional[Hashable] = None) -> str:
        """The viewer page, its scripts loaded from ``script_base``."""
        rv = self._review(spec, result, artifacts, cache_key)
        return viewer.viewer_html(rv, artifacts.get("robot.urdf"), script_base=script_base, status=status)

    def plot_missing(self, spec: dict, result: Optional[dict], artifacts: Mapping[str, str], name: str,
                     cache_key: Optional[Hashable] = None) -> Optional[str]:
        """Why the design has no plot ``name``, or None when it has."""
        return plots.missing(self._review(spec, result, artifacts, cache_key), name)

    def plot_png(self, spec: dict, result: Optional[dict], artifacts: Mapping[str, str], name: str,
                 cache_key: Optional[Hashable] = None) -> bytes:
        """Plot ``name`` as PNG bytes (ValueError when the design has none)."""
        rv = self._review(spec, result, artifacts, cache_key)
        return self._pngs.get(None if cache_key is None else (cache_key, name), lambda: plots.render(rv, name))

    def files(self, spec: dict, result: dict, artifacts: Mapping[str, str],
              cache_key: Optional[Hashable] = None) -> dict[str, str | bytes]:
        """Every file ``modsynth design --out`` writes for the design, by path
        (:func:`engine.export.viewer.design_files`): what ``artifacts.zip`` holds."""
        return self._files.get(cache_key, lambda: viewer.design_files(spec, result, artifacts))

    def asset(self, name: str) -> tuple[bytes, str]:
        """(bytes, media type) of a viewer script; KeyError for any other name."""
        return viewer.asset(name), viewer.ASSET_TYPES[name]
