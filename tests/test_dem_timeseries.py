"""The timeseries' wall forces are means over every step since the last row, not samples at
the rows: checked against the same system advanced one step at a time (split-invariance
makes the two trajectories bit-identical), reading the complete forces on the wall disks
before each step."""

import numpy as np
import pytest

from granflow.dem.diagnostics import TS_COLUMNS
from granflow.dem.simulation import Simulation
from granflow.dem.system import System
from granflow.schema import KIND_BOTTOM_WALL, KIND_TOP_WALL


def test_wall_force_columns_are_means_over_the_steps_of_each_row():
    sim = Simulation(dict(N=150, L_x=12.0, V_top=5.0, seed=1, init_velocity=3.0, progress=False))
    s = sim.system
    s.set_g_p(1.0)  # a soft wall: it comes down ~12 d per time unit until P_w ~ P0
    s.advance(8000, ts_every=8000)  # a packing pressed between both walls; a row at its end
    # starts the sums afresh (without rows they run on: the mean since the last row)
    kind = sim.kind  # by disk id, as the force accessors
    top, bottom = kind == KIND_TOP_WALL, kind == KIND_BOTTOM_WALL
    a = System.from_state_dict(s.state_dict())
    b = System.from_state_dict(s.state_dict())
    every, rows = 40, 12
    f_top, f_bot, p_w = [], [], []
    for _ in range(every * rows):
        fx, fy = a.fx, a.fy  # complete forces of the current step, by id
        f_top.append(fx[top].sum())
        f_bot.append(fx[bottom].sum())
        p_w.append(fy[top].sum() / a.L_x)
        a.advance(1)
    ts = b.advance(every * rows, ts_every=every)
    assert ts.shape == (rows, len(TS_COLUMNS))
    col = {c: i for i, c in enumerate(TS_COLUMNS)}
    f_top = np.reshape(f_top, (rows, every)).mean(axis=1)
    f_bot = np.reshape(f_bot, (rows, every)).mean(axis=1)
    p_w = np.reshape(p_w, (rows, every)).mean(axis=1)
    assert np.count_nonzero(f_top) > 0 and np.count_nonzero(f_bot) > 0
    np.testing.assert_allclose(ts[:, col["F_shear_top"]], f_top, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ts[:, col["F_shear_bottom"]], f_bot, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ts[:, col["P_w"]], p_w, rtol=1e-9, atol=1e-12)
    # the state columns are the state at the row
    assert ts[-1, col["t"]] == pytest.approx(b.t)
    assert ts[-1, col["H"]] == b.H
