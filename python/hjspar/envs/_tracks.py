"""Resolves the env's ``track`` argument to a C++ track, and shares one scenery raster per track."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np

from hjspar._native import core

TrackLike = Any  # a bundled track name, a CSV path, an hjspar.Track or an hjspar._core.Track

_scene_cache: dict[tuple[Any, ...], Any] = {}
_scene_lock = threading.Lock()


def resolve_track(track: TrackLike) -> Any:
    """The C++ ``Track`` for a bundled name ("thruxton"), a CSV path, or a track object."""
    if isinstance(track, core.Track):
        return track
    from hjspar.track import Track  # the Python facade over core.Track

    if isinstance(track, Track):
        return track._native  # the facade has no public accessor for its C++ track yet
    if isinstance(track, (str, Path)):
        path = Path(track)
        if path.suffix == ".csv" or path.exists():
            if not path.is_file():
                raise ValueError(f"track: no such track file: {path}")
            return core.Track.from_csv(str(path))
        return _bundled(str(track))
    raise TypeError(
        f"track: expected a bundled track name, a CSV path or a Track, got {type(track).__name__}"
    )


def _bundled(name: str) -> Any:
    from hjspar import tracks

    if name not in tracks.NAMES:
        raise ValueError(
            f"track: {name!r} is neither a CSV file nor a bundled track ({', '.join(tracks.NAMES)})"
        )
    return core.Track.from_csv(str(tracks.bundled(name)))


def shared_scene(track: Any, options: Any) -> Any:
    """One TrackScene per (track, scene options), shared by every env in the process."""
    fields = (
        "resolution",
        "edge_line_width",
        "curb_width",
        "curb_min_curvature",
        "curb_stripe_length",
        "runoff",
        "wall_height",
        "margin",
    )
    probe = track.position(np.array([0.0, track.length / 3, 2 * track.length / 3]))
    key = (
        track.source,
        round(track.length, 6),
        probe.round(6).tobytes(),
        *(getattr(options, f) for f in fields),
    )
    with _scene_lock:
        scene = _scene_cache.get(key)
        if scene is None:
            if len(_scene_cache) >= 4:
                _scene_cache.pop(next(iter(_scene_cache)))
            scene = core.sim.TrackScene(track, options)
            _scene_cache[key] = scene
        return scene
