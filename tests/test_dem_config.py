"""Parameters: defaults, documented ranges, every bad value refused before any work."""

import math

import pytest

from granflow.config import DEFAULTS, PARAMETERS, ConfigError, make_config, min_L_x
from granflow.dem.cli import main

ISSUE_NAMES = [
    "N", "L_x", "V_top", "seed", "dt", "k_n", "k_t", "e_n", "mu", "gamma_t", "P0", "g_p",
    "polydispersity", "t_production", "snapshot_interval", "checkpoint_interval_s", "threads",
]  # fmt: skip


def test_defaults_are_the_paper_values():
    cfg = make_config()
    for name in ISSUE_NAMES:
        assert name in PARAMETERS and name in DEFAULTS
    assert cfg["k_n"] == 1e5 and cfg["dt"] == 1e-4 and cfg["L_x"] == 60.0
    assert cfg["k_t"] == pytest.approx(2e5 / 7) and cfg["g_p"] == pytest.approx(
        100 * math.sqrt(1e5)
    )
    assert cfg["e_n"] == 0.5 and cfg["mu"] == 0.5 and cfg["gamma_t"] == 0.0 and cfg["P0"] == 1.0
    assert cfg["polydispersity"] == 0.2
    assert cfg["t_production"] / cfg["snapshot_interval"] >= 256


def test_k_t_and_g_p_follow_k_n_unless_given():
    cfg = make_config({"k_n": 4e4})
    assert cfg["k_t"] == pytest.approx(2 * 4e4 / 7)
    assert cfg["g_p"] == pytest.approx(100 * 200.0)
    assert make_config({"k_n": 4e4, "k_t": 1.0})["k_t"] == 1.0


BAD = [
    ({"dt": 0}, "dt"),
    ({"dt": -1e-4}, "dt"),
    ({"dt": 1e-3}, "dt"),  # too large for the contact duration
    ({"e_n": 0.0}, "e_n"),
    ({"e_n": 1.2}, "e_n"),
    ({"mu": -0.1}, "mu"),
    ({"k_n": 0}, "k_n"),
    ({"N": 0}, "N"),
    ({"N": 2.5}, "N"),
    ({"N": 5000, "H_init": 20.0}, "H_init"),  # more disks than fit below H_init
    # 9 columns of 12/9 d, rows 1.155 d apart: 16 rows fit below H_init = 20, 144 < 150 sites
    ({"L_x": 12.0, "H_init": 20.0, "N": 150}, "H_init"),
    ({"polydispersity": 0.7}, "polydispersity"),
    ({"L_x": 3.0}, "L_x"),
    ({"P0": -1}, "P0"),
    ({"g_p": 0}, "g_p"),
    ({"t_production": 0.1, "snapshot_interval": 1.0}, "t_production"),
    ({"snapshot_interval": 1e-6}, "snapshot_interval"),
    ({"threads": 0}, "threads"),
    ({"steady_block": 0.01}, "steady_block"),
    ({"init_spacing": 1.0}, "init_spacing"),
    ({"seed": -1}, "seed"),
    ({"V_top": "fast"}, "V_top"),
    ({"bogus": 1}, "bogus"),
]


@pytest.mark.parametrize("overrides,name", BAD)
def test_bad_parameter_is_refused_with_its_name_and_range(overrides, name):
    with pytest.raises(ConfigError, match=f"'{name}'") as exc:
        make_config(overrides)
    msg = str(exc.value)
    assert "unknown" in msg or "must be" in msg


def test_yaml_file_and_overrides(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("N: 400\nV_top: 1\n")
    cfg = make_config({"V_top": 2.0}, path=p)
    assert cfg["N"] == 400 and cfg["V_top"] == 2.0
    p.write_text("- 1\n")
    with pytest.raises(ConfigError):
        make_config(path=p)


def test_cli_help_lists_every_parameter(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name, (_default, unit, _d, _c) in PARAMETERS.items():
        assert name in out
        assert f"[{unit}]" in out


def test_cli_refuses_bad_parameter_before_work(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["--out", str(out), "--set", "dt=-1"]) == 2
    assert "'dt'" in capsys.readouterr().err
    assert not out.exists()
    assert main(["--out", str(out), "--set", "nonsense=3"]) == 2
    assert not out.exists()


def test_every_accepted_lattice_builds():
    """The validation and the initial state share one lattice: a config at the edge of what
    fits below H_init is accepted exactly when its state can be built."""
    from granflow.dem.setup import initial_state

    for n in (143, 144):
        cfg = make_config({"L_x": 12.0, "H_init": 20.0, "N": n})
        state = initial_state(cfg)
        assert (state["kind"] == 0).sum() == n
    with pytest.raises(ConfigError, match="H_init"):
        make_config({"L_x": 12.0, "H_init": 20.0, "N": 145})


def test_the_system_refuses_the_L_x_the_config_refuses():
    """One L_x minimum (config.min_L_x): a System of disks of diameter d_max and the given skin
    is built at exactly that length and refused below it."""
    from granflow.dem.system import System

    d_max, skin = 1.2, 0.3
    disks = dict(x=[1.0, 2.5], y=[1.0, 1.0], vx=[0, 0], vy=[0, 0], omega=[0, 0],
                 radius=[0.5, d_max / 2], mass=[1.0, 1.0], n_flow=2, n_bottom=0, k_n=1e5,
                 k_t=3e4, e_n=0.5, mu=0.5, gamma_t=0.0, P0=1.0, g_p=math.inf, V_top=0.0,
                 dt=1e-4, skin=skin)  # fmt: skip
    bound = min_L_x(d_max, skin)
    assert System.from_disks(L_x=bound, **disks).L_x == bound
    with pytest.raises(ValueError, match="L_x"):
        System.from_disks(L_x=math.nextafter(bound, 0.0), **disks)
