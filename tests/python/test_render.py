"""Rendering works headless: rgb_array frames are uint8 H x W x 3 for planar (top view)
and 3D (projected view) scenarios, and they show the motion."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENARIOS
from swarmpc import navigation_v0
from swarmpc.render import Projection


@pytest.mark.parametrize("name", ["paper_unicycle", "rigid3d_swap4"])
def test_rgb_array_frames(name):
    env = navigation_v0.parallel_env(config=SCENARIOS / f"{name}.json", render_mode="rgb_array", render_size=(200, 160))
    env.reset(seed=0)
    first = env.render()
    assert isinstance(first, np.ndarray) and first.dtype == np.uint8 and first.shape == (160, 200, 3)
    for _ in range(5):
        env.step({a: env.action_space(a).high for a in env.agents})
    later = env.render()
    assert later.shape == first.shape and not np.array_equal(first, later)
    assert len(np.unique(later.reshape(-1, 3), axis=0)) > 10  # more than a blank canvas
    env.close()


def test_human_mode_without_display_warns_and_returns_none(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = navigation_v0.parallel_env(render_mode="human", max_cycles=3)
    with pytest.warns(UserWarning, match="no display"):
        env.reset(seed=0)
    assert env.render() is None


def test_human_mode_with_a_display_shows_each_new_frame_in_one_window(monkeypatch):
    # A display is reported; matplotlib's Agg backend (set for the suite) stands in for
    # the GUI, so the window is a pyplot figure whose image must be the latest frame.
    import matplotlib.pyplot as plt
    import swarmpc.render as render

    monkeypatch.setattr(render, "has_display", lambda: True)
    monkeypatch.setattr(plt, "pause", lambda _interval: None)
    human = navigation_v0.parallel_env(render_mode="human", max_cycles=5)
    frames = navigation_v0.parallel_env(render_mode="rgb_array", max_cycles=5)
    human.reset(seed=3)
    frames.reset(seed=3)
    figures_before = set(plt.get_fignums())
    for _ in range(3):
        actions = {a: np.full(2, 3.0) for a in human.agents}
        human.step(actions)
        frames.step(actions)
    window = human.unwrapped._renderer._window
    assert window, "human mode with a display must open a window"
    fig, image = window
    assert set(plt.get_fignums()) - figures_before <= {fig.number}  # one window, reused
    np.testing.assert_array_equal(np.asarray(image.get_array()), frames.render())
    human.close()
    assert not plt.fignum_exists(fig.number)


def test_projection_is_orthonormal_and_top_view_for_planar():
    p = Projection(planar=True, view=(0.0, 0.0))
    np.testing.assert_allclose(p(np.array([1.0, 2.0, 0.0])), [1.0, 2.0, 0.0])
    q = Projection(planar=False, view=(-60.0, 30.0))
    np.testing.assert_allclose(q.r @ q.r.T, np.eye(3), atol=1e-12)
