"""Time grids and interpolation shared by the generators, the renderer and the checks.

A trajectory is ``n_states`` joint states evenly spaced over ``duration_s``,
the first at t = 0 and the last at t = duration. What the participant sees is
the trajectory interpolated at the clip's frame times; the dataset checks run
on exactly that interpolation, so no clip shows a motion that was not checked.
"""

from __future__ import annotations

import numpy as np

INTERPOLATIONS = ("cubic", "linear")


def state_times(duration_s: float, n_states: int) -> np.ndarray:
    return np.linspace(0.0, duration_s, n_states)


def frame_times(duration_s: float, fps: int) -> np.ndarray:
    """Times of a clip's frames: ``round(duration * fps)`` frames starting at 0."""
    n = round(duration_s * fps)
    return np.arange(n) / fps


def interpolate(
    states: np.ndarray, *, duration_s: float, times: np.ndarray, kind: str
) -> np.ndarray:
    """The trajectory (n_states, J) evaluated at ``times``: (len(times), J).

    ``cubic`` is the interpolating cubic B-spline through the states (the
    JACO's controller executes its waypoints with a B-spline); ``linear``
    joins them with straight segments (Blossom's motors).
    """
    states = np.asarray(states, dtype=float)
    if states.ndim != 2 or len(states) < 2:
        raise ValueError(f"states must be (n_states >= 2, joints), got shape {states.shape}")
    grid = state_times(duration_s, len(states))
    times = np.clip(np.asarray(times, dtype=float), 0.0, duration_s)
    if kind == "linear":
        return np.column_stack(
            [np.interp(times, grid, states[:, j]) for j in range(states.shape[1])]
        )
    if kind == "cubic":
        from scipy.interpolate import make_interp_spline

        return np.asarray(make_interp_spline(grid, states, k=3, axis=0)(times))
    raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, not {kind!r}")
