r"""The study's checks (paper sections III, IV): one row per run (or seed ensemble) and check.

Inputs: the per-snapshot region-mean series of every run
(:func:`granflow.study.series.region_series` over the regions of :func:`region_masks`), the
study profile table (pointwise quantities) and a summary of each run's wall timeseries
(:func:`wall_summary`). Equation numbers are the printed
numbers of Artoni & Richard, PRE 91, 032202 (2015), LaTeX labels in brackets.
:math:`\langle\cdot\rangle_R` is a mean over region :math:`R` (``bulk``, ``bottom``, ``top``:
:mod:`granflow.study.regions`; the zones and the interior leave out ``edge + W/2`` next to the
walls; ``all``: the whole grid), :math:`g = \partial_y\bar v_x`, :math:`\tau_w = -\langle
F_{shear,top}\rangle / L_x` and :math:`P_w` the wall stresses, :math:`\dot W = -\langle
F_{shear,top}\rangle V_{top}/L_x` the power the top wall puts in (per unit length of the cell).

Every row has a ``kind``: ``physics`` (could come out otherwise: it tests the DEM's dynamics or
one of the paper's assumptions), ``identity`` (holds by construction of the averaging, to the
order stated; a consistency test) or ``measure`` (a quantity, no tolerance). Errors, the
three-state ``status`` and ``resolve_factor`` are those of :mod:`granflow.study.stats`: blocking
of the per-snapshot series of the check for one run, seed scatter for a seed ensemble
(``stat = mean``), never an average of point errors.

The checks (:data:`CHECKS`: kind, target, tolerance, range of W; outside its range a check
has no status):

``mismatch_k`` (physics)
    bulk :math:`(\langle T^k_{xy} g\rangle - \langle\gamma^k\rangle)/\langle T^k_{xy}g\rangle`:
    the kinetic balance, Eq. (29) [fluc1D3b], without the flux divergence, which vanishes in
    a uniform bulk.
``balance_k_bottom`` / ``_top`` (physics)
    :math:`\langle \text{balance}_k\rangle_R / \langle\gamma^k\rangle_R` in the near-wall
    zone: Eq. (29) with the flux divergence, where it matters.
``balance_full_bottom`` / ``_top`` (physics)
    the same with the contact terms, :math:`\langle \text{balance}_k + T^c_{yx}g -
    \gamma^\gamma\rangle_R / \langle\gamma^k\rangle_R`: the residual of Eq. (27) [fluc1D2],
    which does not assume :math:`T^c \approx T^{c*}`; where ``balance_k`` fails and this holds,
    the failure is the :math:`(T^c - T^{c*}):\nabla\bar v` term.
``Tyx_uniform_*``, ``Tyy_uniform_*`` (physics)
    :math:`\langle T_{yx}\rangle_R / \langle T_{yx}\rangle_{bulk} - 1` (and T_yy) for each
    near-wall zone: the momentum balance Eq. (26) [mom1D2], :math:`\partial_y T_{yx} =
    \partial_y T_{yy} = 0` with :math:`T = T^c + T^k`. The uniform shear component is
    :math:`T_{yx}` (:math:`\partial_i T_{ij}` with :math:`\partial_x = 0` leaves
    :math:`\partial_y T_{yx}`); :math:`T^c_{xy} - T^c_{yx} = \sum w^F |l| f_t` (``Tc_asym``)
    is the torque density, non-zero where the non-rotating wall disks take torque.
``Tyx_wall``, ``Tyx_wall_bottom``, ``Tyy_wall`` (physics, tolerance 2 %)
    :math:`\langle T_{yx}\rangle_{bulk}/\tau_w - 1`, the same against the bottom wall's
    :math:`\tau_b = \langle F_{shear,bottom}\rangle/L_x` and :math:`-\langle T_{yy}
    \rangle_{bulk}/\langle P_w\rangle - 1`, wall forces from the run's whole production
    timeseries; the bulk stress must carry both walls' forces (momentum balance: in a steady
    state the grains' x momentum is constant, so the two walls' forces cancel). Over a finite
    production :math:`T_{yx}/\tau_w - 1` = ``momentum_advection`` - ``momentum_storage`` +
    ``momentum_bulk``: where the first two do not vanish the flow is not steady on the scale of
    the check, whatever its blocking error says.
``momentum_bulk``, ``momentum_bulk_bottom`` (identity, tolerance 5 %)
    :math:`(\langle T^c_{yx} + K\rangle_{bulk} + \Delta Q_{top}/(L_x T))/\tau_w - 1` and
    :math:`(\langle T^c_{yx} + K\rangle_{bulk} - \Delta Q_{bottom}/(L_x T))/\tau_b - 1`:
    the bulk's exact x-momentum balance over the production, with the momentum stored above
    (below) the bulk and carried across it (:mod:`granflow.study.momentum`); holds by
    construction (the DEM conserves momentum pair by pair) up to the snapshots' sampling and
    the window's edges: a consistency test of the averaging and of the wall records. Its
    error: the scatter of the balance over 16 blocks of snapshots (each block with its own
    storage term, so that slow modes cancel block by block) with the wall's error.
``momentum_storage``, ``momentum_advection`` (measures)
    :math:`\Delta Q_{top}/(L_x T \tau_w)`, the x momentum stored above the bulk over the
    production, and :math:`(\langle T^k_{xy}\rangle - \langle K\rangle)_{bulk}/\tau_w`, the
    momentum carried across the bulk by the mean flow (rho v_x v_y) rather than by the
    fluctuations; both vanish in a steady state (errors: blocks as above).
``P_over_P0`` (physics)
    :math:`-\langle T_{yy}\rangle_{bulk}/P_0`: did the run's wall control deliver P0.
``TcTcs_bulk``, ``TcTcs_bottom``, ``TcTcs_top``, ``TcTcs_wall`` (physics)
    the paper's assumption :math:`T^c \approx T^{c*}` (below Eq. (28)), pointwise:
    :math:`\sqrt{(\langle\sum_{ij}(T^c_{ij}-T^{c*}_{ij})^2\rangle_R - n^2)/\langle\sum_{ij}
    (T^c_{ij})^2\rangle_R}` (``wall``: the first layers, edge/2 to 2 edge from either wall,
    whatever W) with the noise :math:`n^2 = \langle\sum_{ij}
    \sigma^2(T^c_{ij}-T^{c*}_{ij})\rangle_R` subtracted; error :math:`n/\sqrt{\langle\sum
    (T^c_{ij})^2\rangle_R}` (the pointwise noise: conservative). Per component and region also
    as measures ``TcTcs_<ij>_<region>`` (rms of :math:`(T^c_{ij}-T^{c*}_{ij})/|T^c_{ij}|`).
``energy_budget`` (physics, per run: ``window`` NaN, ``method`` ``-``)
    :math:`(D + \dot E)/\dot W - 1` over the snapshots, with :math:`D = -\langle\sum_c
    \vec f_{pq}\cdot(\vec v_p - \vec v_q)\rangle / L_x` the power of all contact forces (the
    dissipation rate: elastic storage and the torque work on the rotations average out),
    :math:`\dot E` the rate of change of the kinetic energy per length over the production
    (``ke_rate``, from the timeseries) and :math:`\dot W` from the x force of the grains on the
    top-wall disks in the same snapshots plus the normal work of the moving wall,
    :math:`\dot W_n = -\langle P_w\, dH/dt\rangle` (``normal_power``, from the timeseries:
    about 0 with the paper's nearly fixed wall, -0.1 to -1 % of the shear power with the
    filtered production wall, which rises when P_w > P0): the energy the wall puts in is
    dissipated or stored.
``energy_budget_ts`` (physics, per run)
    the same with :math:`\dot W` from the whole production timeseries (12 800 rows instead of
    the 256 snapshots); errors combined in quadrature.
``steady_ke`` (physics, per run)
    :math:`\dot E/\dot W`: is the production steady (0 in a steady state).
``dissipation_cg`` (identity)
    :math:`\int(\gamma^k + \gamma^\gamma)\,dy / D - 1` over the grid: with the wall disks'
    own velocities Babic's :math:`\gamma^k` is the contact power, and the paper's
    :math:`\gamma^k + \gamma^\gamma` equals it to leading order (appendix A). The grid ends at
    the wall-disk centres, so the part of the wall contacts' weight outside the grid is missing
    (about a quarter of a wall contact's weight at W = 1 d, more for wider windows): evaluated
    for W ≤ 2 d only.
``mismatch_c`` (identity)
    bulk :math:`(\langle T^c_{yx}g\rangle - \langle\gamma^\gamma\rangle)/\langle T^c_{yx}
    g\rangle`. By Eq. (20) [ggg] :math:`\gamma^\gamma = T^{c*}_{yx} g`, so this is
    :math:`\langle (T^c_{yx} - T^{c*}_{yx})g\rangle / \langle T^c_{yx} g\rangle` for any
    contact law: once :math:`T^c \approx T^{c*}` (``TcTcs_*``, the content), "the contact
    stress power is dissipated locally" follows by construction. Its bulk value is small also
    because, with a Heaviside window, the w^F and w^S weights of every branch sum to the same
    total over the grid.
``Dy_ratio`` (identity)
    :math:`\langle D_y\rangle_{bulk}\sqrt{12}/W` (Heaviside only): 1 for a locally uniform
    density (appendix B).
``babic_gamma_k``, ``babic_Tk_xy`` (identity, ``babic`` rows)
    :math:`(\langle\gamma^k_B\rangle - \langle\gamma^k\rangle - \langle\gamma^\gamma\rangle)
    /\langle\gamma^k_B\rangle` and :math:`\langle T^k_{xy,B}\rangle/\langle T^k_{xy}\rangle -
    1` in the bulk, B = Babic's fluctuations against v̄ at the window centre: to leading order
    Babic's γ^k holds the affine part γ^γ and his T^k_xy is the paper's. So Babic's kinetic
    mismatch is :math:`\approx -\langle P^c\rangle/\langle P^k\rangle` (measure
    ``mismatch_k_from_artoni``); T^γ has only an xx component and does no work.

``dissipation_ledger`` (identity, per run; runs with the contacts' energy terms and the
    simulator's energy ledger): :math:`\langle\sum_c (D_n + D_t + D_{slip})\rangle / L_x` over
    the snapshots against the ledger's dissipation rate over the production (the same terms
    summed every step, :func:`wall_summary`): the snapshots sample the ledger's integrand,
    which holds by construction up to the sampling and the O(dt) difference of the discrete
    and continuous terms (granflow.dem.contact): a consistency test of the snapshot columns
    (it failed, -16 to -22 %, while ``power_slip`` left out the sliding limit's motion). The
    ledger is the exact time mean of what the snapshots sample, so the error is the
    snapshots' own.
    ``dissipation_rate`` (measure): the ledger's rate, its error that of a steady mean.
``energy_ledger`` (identity, per run, tolerance 1 %): the simulator's energy ledger over the
    production (run.json ``energy_ledger.production``, granflow.dem.ledger): (work in -
    dissipated - change of kinetic and elastic energy) / max(work in, dissipated), exact (no
    error). The DEM's conservation test: it closes to the integrator's first-order error (8e-4
    at dt = 1e-4, docs/dem.md); the simulator's own verdict (``closes``) scales its tolerance
    with dt, this check holds the paper's dt = 1e-4 to 1 %. Measures
    ``ledger_<channel>_share``: the ledger's dissipation by channel (``normal``,
    ``tangential``, ``slip``, ``open``: the spring energy discarded when a contact opens) over
    its total.

The DEM's own dissipation (measures; runs with the contacts' energy terms, i.e. granflow's
simulator since 2026-12-20; imported LAMMPS runs have none of them):
``dissipated_vs_contact_power`` (per run) :math:`\langle\sum_c D_c\rangle / \langle
-\sum_c \vec f\cdot(\vec v_p - \vec v_q)\rangle - 1`: the part of the contact power that
the snapshots do not see dissipated (the elastic storage, the spring energy discarded when a
contact opens and the torque work on the rotations);
``gamma_minus_D_<region>`` :math:`\langle\gamma^k + \gamma^\gamma - D\rangle_R /
\langle D\rangle_R` (``babic``: :math:`\gamma^k - D`), the paper's "rate of conversion of
kinetic energy to other forms" less the true dissipation, pointwise (the storage and transport
of elastic energy); ``D_n_share_<region>``, ``D_t_share_<region>``, ``D_slip_share_<region>``
:math:`\langle D_{channel}\rangle_R/\langle D\rangle_R`, collisions (normal dashpot),
tangential dashpot and Coulomb sliding, in the bulk and the near-wall zones.

Measures: ``gamma_dot`` (bulk g), ``P`` (:math:`-\langle T_{yy}\rangle_{bulk}`, the run's own
pressure), ``I`` (:math:`g d/\sqrt{P/\rho_s}` with the run's own P, :math:`\rho_s = 4/\pi`),
``I_global`` (:math:`V_{top}/H` and P0), ``ke_rate`` (:math:`\dot E`), ``mu_eff``
(:math:`\langle T_{yx}\rangle/(-\langle T_{yy}\rangle)`, bulk), ``nu``, ``H`` (y_top),
``tau_wall``, ``P_wall``, ``wall_power``, ``normal_power``, ``wall_power_snap``, ``dissipation``,
``stress_power_budget`` (:math:`\int (T^c_{yx} + T^k_{xy}) g\,dy/\dot W - 1`: short of 0 by
the slip of the grains at the walls, where the wall's work is dissipated without a mean
velocity gradient on the grid), ``Tasym_bottom`` / ``_top`` (:math:`\langle T^c_{xy} -
T^c_{yx}\rangle_R / \langle T_{yx}\rangle_{bulk}`), ``Txy_over_Tyx`` (bulk),
``mismatch_k_from_artoni``.
"""

from dataclasses import dataclass

import numpy as np
import pandas as pd

from granflow.study import stats
from granflow.study.regions import RHO_SOLID, Regions, require_columns

GROUP = ["V_top", "seed", "window", "method", "kernel"]
TENSOR = ("xx", "xy", "yx", "yy")
ZONES = ("bottom", "top")
RUN_METHOD = "-"  # method of the per-run rows (energy budget, wall forces)
#: the ledger's dissipation channels that a snapshot's contact energy terms also see (not the
#: spring energy discarded when a contact opens, ``diss_open``)
LEDGER_DISSIPATED = ("diss_normal", "diss_tangential", "diss_slip")


@dataclass(frozen=True)
class Check:
    kind: str  # physics | identity
    target: float
    tolerance: float
    min_window: float = 0.0  # the check is evaluated for min_window <= W <= max_window
    max_window: float = np.inf


#: the checks with a tolerance (module doc); asserted on the quick case by tests/test_workflow.py
CHECKS = {
    "mismatch_k": Check("physics", 0.0, 0.10),
    "balance_k_bottom": Check("physics", 0.0, 0.20),
    "balance_k_top": Check("physics", 0.0, 0.20),
    "balance_full_bottom": Check("physics", 0.0, 0.20),
    "balance_full_top": Check("physics", 0.0, 0.20),
    "Tyx_uniform_bottom": Check("physics", 0.0, 0.05),
    "Tyx_uniform_top": Check("physics", 0.0, 0.05),
    "Tyy_uniform_bottom": Check("physics", 0.0, 0.05),
    "Tyy_uniform_top": Check("physics", 0.0, 0.05),
    "Tyx_wall": Check("physics", 0.0, 0.02),
    "Tyx_wall_bottom": Check("physics", 0.0, 0.02),
    "Tyy_wall": Check("physics", 0.0, 0.02),
    "momentum_bulk": Check("identity", 0.0, 0.05),
    "momentum_bulk_bottom": Check("identity", 0.0, 0.05),
    "P_over_P0": Check("physics", 1.0, 0.05),
    "TcTcs_bulk": Check("physics", 0.0, 0.05),
    "TcTcs_bottom": Check("physics", 0.0, 0.05),
    "TcTcs_top": Check("physics", 0.0, 0.05),
    "TcTcs_wall": Check("physics", 0.0, 0.05),
    "energy_budget": Check("physics", 0.0, 0.05),
    "energy_budget_ts": Check("physics", 0.0, 0.05),
    "steady_ke": Check("physics", 0.0, 0.05),
    "dissipation_cg": Check("identity", 0.0, 0.05, max_window=2.0),
    "mismatch_c": Check("identity", 0.0, 0.05),
    "Dy_ratio": Check("identity", 1.0, 0.02),
    "babic_gamma_k": Check("identity", 0.0, 0.05),
    "babic_Tk_xy": Check("identity", 0.0, 0.05),
    "dissipation_ledger": Check("identity", 0.0, 0.05),
    "energy_ledger": Check("identity", 0.0, 0.01),
}

COLUMNS = GROUP + [
    "stat",
    "n_seeds",
    "n_snapshots",
    "check",
    "kind",
    "value",
    "se",
    "se_blocking",
    "se_source",
    "z",
    "target",
    "tolerance",
    "k_sigma",
    "status",
    "resolve_factor",
    "alpha",
]

SERIES_REGIONS = ("bulk", "bottom", "top", "interior", "all")


def region_masks(regions: Regions, y_top: float):
    """The ``masks(y, W)`` of :func:`granflow.study.series.region_series` for a run of height
    ``y_top``: bulk, near-wall zones and interior (``edge + W/2`` from the walls), all."""
    regions.check_has_bulk(y_top)

    def masks(y, W):
        return {
            "bulk": regions.mask("bulk", y, y_top),
            "bottom": regions.mask("bottom", y, y_top, W / 2),
            "top": regions.mask("top", y, y_top, W / 2),
            "interior": regions.mask("interior", y, y_top, W / 2),
            "all": np.ones(len(y), dtype=bool),
        }

    return masks


@dataclass(frozen=True)
class PressureLaw:
    """How the production's top-wall law pins the mean wall pressure: P_w - P0 = dQ/dt with
    Q = a H + b Pbar, so that <P_w> - P0 = (Q_end - Q_start) / T exactly.

    The paper's law dH/dt = (P_w - P0) L_x / g_p gives a = g_p / L_x, b = 0. The filtered law
    (:class:`granflow.dem.wall.WallLaw` PREPARATION), dH/dt = (Pbar - P0) L_x / g_s + (P_w -
    Pbar) L_x / g_f with dPbar/dt = (P_w - Pbar) / tau, gives P_w - P0 = (g_s / L_x) dH/dt +
    (1 - g_s / g_f)(P_w - Pbar) = d/dt [(g_s / L_x) H + tau (1 - g_s / g_f) Pbar]. The error of
    <P_w> is then that of the boundary term, sqrt(2 var Q) / T, not the blocking error of P_w:
    the wall's own motion pins the mean (how much this changes the errors: docs/workflow.md,
    below the checks table)."""

    a: float  # dQ/dH
    b: float  # dQ/dPbar
    tau: float  # the running mean's time, for Pbar rebuilt from the timeseries rows

    @classmethod
    def of_run(cls, params: dict, L_x: float) -> "PressureLaw | None":
        """The law of a run's production from run.json ``parameters``; None when the wall does
        not pin <P_w> (a fixed height, g_p = inf) or the law is unknown."""
        law = params.get("production_wall", "paper")
        g_p = float(params.get("g_p", np.inf))
        if law == "paper":
            return None if not np.isfinite(g_p) else cls(g_p / L_x, 0.0, 0.0)
        if law == "filtered" and "production_g_p" in params and "prep_filter_time" in params:
            g_s, tau = float(params["production_g_p"]), float(params["prep_filter_time"])
            if not np.isfinite(g_s):
                return None
            return cls(g_s / L_x, tau * (1.0 - g_s / g_p), tau)
        return None

    def q(self, t: np.ndarray, h: np.ndarray, p_w: np.ndarray) -> np.ndarray:
        """Q at the timeseries rows; Pbar rebuilt as the running mean of the rows' P_w."""
        if self.b == 0.0:
            return self.a * h
        pbar = np.empty_like(p_w)
        pbar[0] = p_w[0]
        for k in range(1, len(p_w)):
            pbar[k] = pbar[k - 1] + (p_w[k] - pbar[k - 1]) * min(1.0, (t[k] - t[k - 1]) / self.tau)
        return self.a * h + self.b * pbar

    def mean_se(self, t: np.ndarray, h: np.ndarray, p_w: np.ndarray) -> float:
        """Error of the production's <P_w>: the boundary term's, sqrt(2 var Q) / T."""
        span = float(t[-1] - t[0]) + float(np.median(np.diff(t)))
        return float(np.sqrt(2.0) * np.std(self.q(t, h, p_w)) / span)


def wall_summary(ts: pd.DataFrame, L_x: float, v_top: float,
                 law: "PressureLaw | None" = None) -> dict:  # fmt: skip
    """Means and errors of a production timeseries: ``tau_wall`` (-F_shear_top/L_x),
    ``tau_wall_bottom`` (F_shear_bottom/L_x, the grains' drag on the fixed bottom wall, when
    the timeseries has the column), ``P_wall`` (P_w), ``wall_power`` (-F_shear_top V_top /
    L_x), ``normal_power`` (-P_w dH/dt, the work of the wall's vertical motion on the grains
    per time and length, trapezoidal between the rows), and ``ke_rate``, the rate of change of
    the kinetic energy (translational + rotational) per length, from the means of the two
    halves of the production, ``(<E>_2 - <E>_1) / (L_x T/2)``; with the simulator's energy
    ledger (:data:`LEDGER_DISSIPATED` columns) also ``dissipation_rate``, the energy the
    contacts dissipated over the production per time and length (the cumulative columns'
    change; its error the blocking error of the row-to-row rate); each with ``<name>_se``.

    Errors are blocking errors, except with the production's wall ``law``
    (:class:`PressureLaw`): then <P_w>'s error is its boundary term's, and each wall force x is
    split by regression into beta P_w + r (at V_top = 100 the shear forces follow P_w with
    correlation 0.95): se(<x>)^2 = se_blocking(<r>)^2 + (beta se(<P_w>))^2, the cross term
    neglected (r is uncorrelated with P_w at equal times by construction)."""
    require_columns(ts, ["t", "F_shear_top", "P_w", "H", "ke_trans", "ke_rot"], "timeseries")
    out = {}
    p_w = ts["P_w"].to_numpy()
    series = [
        ("tau_wall", -ts["F_shear_top"].to_numpy() / L_x),
        ("wall_power", -ts["F_shear_top"].to_numpy() * v_top / L_x),
    ]
    if "F_shear_bottom" in ts:  # timeseries written before the column existed lack it
        series.append(("tau_wall_bottom", ts["F_shear_bottom"].to_numpy() / L_x))
    out["P_wall"] = float(np.mean(p_w))
    pinned = law is not None and len(p_w) > 2 and np.std(p_w) > 0
    if pinned:
        p_se = law.mean_se(ts["t"].to_numpy(), ts["H"].to_numpy(), p_w)
    else:
        p_se = stats.series_error(p_w)[0]
    out["P_wall_se"] = p_se
    dp = p_w - p_w.mean()
    for name, x in series:
        out[name] = float(np.mean(x))
        if pinned:
            beta = float(np.dot(x - x.mean(), dp) / np.dot(dp, dp))
            out[f"{name}_se"] = float(np.hypot(stats.series_error(x - beta * p_w)[0],
                                               beta * p_se))  # fmt: skip
        else:
            out[f"{name}_se"] = stats.series_error(x)[0]
    t = ts["t"].to_numpy()
    p_w, h = ts["P_w"].to_numpy(), ts["H"].to_numpy()
    if len(t) > 1:
        normal = -0.5 * (p_w[1:] + p_w[:-1]) * np.diff(h) / np.diff(t)
        out["normal_power"] = float(np.mean(normal))
        out["normal_power_se"] = stats.series_error(normal)[0]
    else:
        out["normal_power"], out["normal_power_se"] = 0.0, np.nan
    if all(c in ts for c in LEDGER_DISSIPATED) and len(t) > 1:
        # the energy ledger: dissipated by the contacts over the production, per time and length
        d = ts[list(LEDGER_DISSIPATED)].sum(axis=1).to_numpy()
        out["dissipation_rate"] = float((d[-1] - d[0]) / (L_x * (t[-1] - t[0])))
        out["dissipation_rate_se"] = stats.series_error(np.diff(d) / np.diff(t) / L_x)[0]
    e = (ts["ke_trans"] + ts["ke_rot"]).to_numpy() / L_x
    half = len(e) // 2
    span = 0.5 * (t[-1] - t[0]) if len(t) > 1 else np.nan
    first, second = e[:half], e[half : 2 * half]
    out["ke_rate"] = float((second.mean() - first.mean()) / span)
    se = np.hypot(stats.series_error(first)[0], stats.series_error(second)[0])
    out["ke_rate_se"] = float(se / span)
    return out


def _series_of(sub: pd.DataFrame) -> dict:
    """``{region: {column: array over snapshots}}`` of one run, window and method."""
    sub = sub.sort_values(["region", "snapshot"])
    num = [c for c in sub.columns if sub[c].dtype.kind in "fiu"]
    vals = sub[num].to_numpy(dtype=float)
    region = sub["region"].to_numpy(dtype=object)
    out = {}
    for r in pd.unique(region):
        block = vals[region == r]
        out[r] = {c: block[:, j] for j, c in enumerate(num)}
    return out


def _ratio_minus_1(a, b):
    return lambda m: m[a] / m[b] - 1.0


def _row(check, value, x=None, se=None, kind=None):
    """One result: value and either its per-snapshot series ``x`` or a given error ``se``."""
    alpha = np.nan
    if x is not None:
        se, alpha = stats.series_error(x)
    kind = kind or (CHECKS[check].kind if check in CHECKS else "measure")
    return {"check": check, "kind": kind, "value": float(value), "se": float(se),
            "alpha": alpha}  # fmt: skip


def _profile_checks(R: dict, W: float, method: str, kernel: str, p0: float, y_top: float,
                    v_top: float, wall: dict) -> list[dict]:  # fmt: skip
    """Checks of one run, window and method from its region series ``R``."""
    bulk = R["bulk"]
    rows = []

    def add(name, fn, cols):
        value, x = stats.combine(fn, cols)
        rows.append(_row(name, value, x))

    add("mismatch_k", lambda m: (m["p"] - m["g"]) / m["p"],
        {"p": bulk["power_k"], "g": bulk["gamma_k"]})  # fmt: skip
    add("mismatch_c", lambda m: (m["p"] - m["g"]) / m["p"],
        {"p": bulk["power_c"], "g": bulk["gamma_gamma"]})  # fmt: skip
    for zone in ZONES:
        z = R[zone]
        add(f"balance_k_{zone}", lambda m: m["b"] / m["g"],
            {"b": z["balance_k"], "g": z["gamma_k"]})  # fmt: skip
        add(f"balance_full_{zone}", lambda m: (m["b"] + m["p"] - m["gg"]) / m["g"],
            {"b": z["balance_k"], "p": z["power_c"], "gg": z["gamma_gamma"],
             "g": z["gamma_k"]})  # fmt: skip
        for comp in ("yx", "yy"):
            add(f"T{comp}_uniform_{zone}", _ratio_minus_1("z", "b"),
                {"z": z[f"T_{comp}"], "b": bulk[f"T_{comp}"]})  # fmt: skip
        add(f"Tasym_{zone}", lambda m: m["a"] / m["b"],
            {"a": z["Tc_asym"], "b": bulk["T_yx"]})  # fmt: skip
    add("P_over_P0", lambda m: -m["t"] / p0, {"t": bulk["T_yy"]})
    if kernel == "heaviside":
        add("Dy_ratio", lambda m: m["d"] * np.sqrt(12.0) / W, {"d": bulk["Dy"]})
    add("gamma_dot", lambda m: m["g"], {"g": bulk["dvx_dy"]})
    add("P", lambda m: -m["t"], {"t": bulk["T_yy"]})
    add("I", lambda m: m["g"] / np.sqrt(-m["t"] / RHO_SOLID),
        {"g": bulk["dvx_dy"], "t": bulk["T_yy"]})  # fmt: skip
    add("mu_eff", lambda m: -m["s"] / m["t"], {"s": bulk["T_yx"], "t": bulk["T_yy"]})
    add("Txy_over_Tyx", lambda m: m["a"] / m["b"], {"a": bulk["T_xy"], "b": bulk["T_yx"]})
    add("nu", lambda m: m["n"], {"n": bulk["nu"]})
    rows.append(_row("H", y_top, se=np.nan))
    rows.append(_row("I_global", (v_top / y_top) / np.sqrt(p0 / RHO_SOLID), se=np.nan))

    # bulk stresses against the wall forces of the whole production timeseries
    for name, field, sign, w in (("Tyx_wall", "T_yx", 1.0, "tau_wall"),
                                 ("Tyx_wall_bottom", "T_yx", 1.0, "tau_wall_bottom"),
                                 ("Tyy_wall", "T_yy", -1.0, "P_wall")):  # fmt: skip
        if w not in wall:
            continue
        x = sign * bulk[field]
        x_se, alpha = stats.series_error(x)
        mean, ref, ref_se = float(x.mean()), wall[w], wall[f"{w}_se"]
        rows.append(_row(name, mean / ref - 1.0, se=np.hypot(x_se / ref, mean * ref_se / ref**2)))
        rows[-1]["alpha"] = alpha
    if "momentum" in wall:
        rows += _momentum_checks(bulk, wall)

    # energy: the coarse-grained dissipation and stress power integrated over the grid
    a = R["all"]
    length = float(a["n_points"][0] * a["dy"][0])
    L_x = float(a["L_x"][0])
    # Babic's gamma_k already holds the affine part gamma_gamma (module doc)
    gg = np.zeros_like(a["gamma_gamma"]) if method == "babic" else a["gamma_gamma"]
    diss = {"gk": a["gamma_k"], "gg": gg, "cp": a["contact_power"]}
    add("dissipation_cg", lambda m: length * (m["gk"] + m["gg"]) / (m["cp"] / L_x) - 1.0, diss)
    power = {"pc": a["power_c"], "pk": a["power_k"], "f": a["F_top_x"]}
    add("stress_power_budget",
        lambda m: length * (m["pc"] + m["pk"]) / (-m["f"] * v_top / L_x) - 1.0, power)  # fmt: skip
    if "D" in bulk:  # the DEM's own dissipation, coarse-grained (runs with energy columns)
        for region in ("bulk",) + ZONES:
            z = R[region]
            add(f"gamma_minus_D_{region}", lambda m: m["g"] / m["d"],
                {"g": z["gamma_minus_D"], "d": z["D"]})  # fmt: skip
            for channel in ("n", "t", "slip"):
                add(f"D_{channel}_share_{region}", lambda m: m["c"] / m["d"],
                    {"c": z[f"D_{channel}"], "d": z["D"]})  # fmt: skip
    return rows


#: blocks of snapshots of the momentum balance's error (each with its own storage term)
MOMENTUM_BLOCKS = 16


def _momentum_checks(bulk: dict, wall: dict) -> list[dict]:
    """``momentum_bulk``, ``momentum_bulk_bottom``, ``momentum_storage`` and
    ``momentum_advection`` (module doc) from the bulk's stress series and the run's
    per-snapshot momentum terms (matched by snapshot)."""
    mom = wall["momentum"]
    snaps = mom["snapshot"].to_numpy()
    at = np.searchsorted(snaps, bulk["snapshot"])
    if np.any(at >= len(mom)) or np.any(snaps[np.minimum(at, len(mom) - 1)] != bulk["snapshot"]):
        raise ValueError("the momentum terms do not cover the snapshots of the region series")
    t = mom["t"].to_numpy()[at]
    k = mom["K"].to_numpy()[at]
    x = bulk["Tc_yx"] + k
    n = len(x)
    nb = min(MOMENTUM_BLOCKS, (n - 1) // 2)
    if nb < 2:
        return []
    edges = np.linspace(0, n - 1, nb + 1).round().astype(int)
    L_x = wall["L_x"]

    def blockwise(per_block):
        """Mean over the blocks (edges shared: their storage terms add up) and its error."""
        vals = np.array([per_block(i0, i1) for i0, i1 in zip(edges[:-1], edges[1:], strict=True)])
        w = np.diff(t[edges])
        mean = float(np.sum(vals * w) / np.sum(w))
        return mean, float(np.std(vals, ddof=1) / np.sqrt(nb))

    def stored(q, sign):
        """The per-block storage terms of Q = ``q``, with the sign of its wall's balance."""
        qs = mom[q].to_numpy()[at]
        return lambda i0, i1: sign * (qs[i1] - qs[i0]) / (L_x * (t[i1] - t[i0]))

    rows = []
    terms = (("momentum_bulk", "tau_wall", "Q_top", 1.0),
             ("momentum_bulk_bottom", "tau_wall_bottom", "Q_bottom", -1.0))  # fmt: skip
    for name, w, q, sign in terms:
        if w not in wall:
            continue
        storage = stored(q, sign)
        value, se = blockwise(lambda i0, i1, s=storage: float(x[i0:i1].mean()) + s(i0, i1))
        ref, ref_se = wall[w], wall[f"{w}_se"]
        se = np.hypot(se / ref, value * ref_se / ref**2)
        rows.append(_row(name, value / ref - 1.0, se=se, kind="identity"))
    tau = wall["tau_wall"]
    value, se = blockwise(stored("Q_top", 1.0))
    rows.append(_row("momentum_storage", value / tau, se=se / tau))
    advected = bulk["Tk_xy"] - k
    value, se = blockwise(lambda i0, i1: float(advected[i0:i1].mean()))
    rows.append(_row("momentum_advection", value / tau, se=se / tau))
    return rows


def _run_checks(R: dict, v_top: float, wall: dict) -> list[dict]:
    """Per-run checks (any window): the energy budget and the wall forces in the snapshots."""
    a = R["all"]
    L_x = float(a["L_x"][0])
    cols = {"cp": a["contact_power"], "f": a["F_top_x"]}
    rows = []
    rate, rate_se = wall["ke_rate"], wall["ke_rate_se"]
    wn, wn_se = wall.get("normal_power", 0.0), wall.get("normal_power_se", 0.0)
    # D + dE/dt = W: the wall's power (shear + normal) is dissipated or stored as kinetic energy
    value, x = stats.combine(
        lambda m: (m["cp"] / L_x + rate) / (-m["f"] * v_top / L_x + wn) - 1.0, cols
    )
    w_snap = -np.mean(a["F_top_x"]) * v_top / L_x + wn
    se = np.sqrt(stats.series_error(x)[0] ** 2 + (rate_se / w_snap) ** 2
                 + ((value + 1.0) * np.nan_to_num(wn_se) / w_snap) ** 2)  # fmt: skip
    rows.append(_row("energy_budget", value, se=se))
    d_se = stats.series_error(a["contact_power"] / L_x)[0]
    d = float(a["contact_power"].mean()) / L_x
    w = wall["wall_power"] + wn
    w_se = np.hypot(wall["wall_power_se"], np.nan_to_num(wn_se))
    se = np.sqrt(d_se**2 + rate_se**2 + ((d + rate) * w_se / w) ** 2) / w
    rows.append(_row("energy_budget_ts", (d + rate) / w - 1.0, se=se))
    rows.append(_row("steady_ke", rate / w, se=np.hypot(rate_se / w, rate * w_se / w**2)))
    rows.append(_row("ke_rate", rate, se=rate_se))
    rows.append(_row("dissipation", d, a["contact_power"] / L_x))
    if "dissipated" in a:  # runs with the contacts' energy terms
        both = {"d": a["dissipated"], "cp": a["contact_power"]}
        value, x = stats.combine(lambda m: m["d"] / m["cp"] - 1.0, both)
        rows.append(_row("dissipated_vs_contact_power", value, x))
        if "dissipation_rate" in wall:  # the run's energy ledger (DEM timeseries)
            # the ledger is the exact time mean over the production that the snapshots
            # sample: the error is the snapshots' sampling error alone
            ref = wall["dissipation_rate"]
            x = a["dissipated"] / L_x
            rows.append(_row("dissipation_ledger", float(x.mean()) / ref - 1.0,
                             se=stats.series_error(x)[0] / abs(ref)))  # fmt: skip
            rows.append(_row("dissipation_rate", ref, se=wall["dissipation_rate_se"]))
    rows.append(_row("wall_power_snap", -a["F_top_x"].mean() * v_top / L_x,
                     -a["F_top_x"] * v_top / L_x))  # fmt: skip
    for name in ("wall_power", "normal_power", "tau_wall", "tau_wall_bottom", "P_wall"):
        if name in wall:
            rows.append(_row(name, wall[name], se=wall[f"{name}_se"]))
    if "ledger" in wall:  # the simulator's energy ledger over the production (run.json)
        rows += _ledger_rows(wall["ledger"])
    return rows


def _ledger_rows(ledger: dict) -> list[dict]:
    """``energy_ledger`` (the closure over the turnover, exact: no error) and the shares of
    the ledger's dissipation by channel over the production."""
    turnover = max(abs(ledger["work_in"]), ledger["dissipated"])
    if not turnover > 0:
        return []
    rows = [_row("energy_ledger", ledger["closure"] / turnover, se=0.0)]
    for channel in ("normal", "tangential", "slip", "open"):
        share = ledger[f"diss_{channel}"] / ledger["dissipated"]
        rows.append(_row(f"ledger_{channel}_share", share, se=0.0))
    return rows


def _babic_checks(B: dict, A: dict) -> list[dict]:
    """Babic's kinetic terms against the paper's (same run and window), bulk means."""
    bb, ab = B["bulk"], A["bulk"]
    rows = []
    cols = {"gb": bb["gamma_k"], "ga": ab["gamma_k"], "gg": ab["gamma_gamma"],
            "kb": bb["Tk_xy"], "ka": ab["Tk_xy"], "pa": ab["power_k"]}  # fmt: skip
    for name, fn in (
        ("babic_gamma_k", lambda m: (m["gb"] - m["ga"] - m["gg"]) / m["gb"]),
        ("babic_Tk_xy", lambda m: m["kb"] / m["ka"] - 1.0),
        ("mismatch_k_from_artoni", lambda m: (m["pa"] - m["ga"] - m["gg"]) / m["pa"]),
    ):
        value, x = stats.combine(fn, cols)
        rows.append(_row(name, value, x))
    return rows


def _pointwise_tc_tcs(prof: pd.DataFrame, regions: Regions, W: float) -> list[dict]:
    """T^c vs T^c* pointwise over the bulk and the near-wall zones of one run profile."""
    y, y_top = prof["y"].to_numpy(), float(prof["y_top"].iloc[0])
    cols = {}
    for c in TENSOR:
        for name in (f"dTcs_{c}", f"dTcs_{c}_se", f"Tc_{c}"):
            cols[name] = prof[name].to_numpy()
    rows = []
    dist = np.minimum(y, y_top - y)
    wall = (dist >= 0.5 * regions.edge) & (dist <= 2.0 * regions.edge)
    for region in ("bulk",) + ZONES + ("wall",):
        if region == "wall":
            m = wall
        else:
            m = regions.mask(region, y, y_top, 0.0 if region == "bulk" else W / 2)
        d = {c: cols[f"dTcs_{c}"][m] for c in TENSOR}
        e = {c: cols[f"dTcs_{c}_se"][m] for c in TENSOR}
        t = {c: cols[f"Tc_{c}"][m] for c in TENSOR}
        num = sum(np.mean(d[c] ** 2) for c in TENSOR)
        noise = sum(np.mean(e[c] ** 2) for c in TENSOR)
        den = sum(np.mean(t[c] ** 2) for c in TENSOR)
        value = np.sqrt(max(num - noise, 0.0) / den)
        rows.append(_row(f"TcTcs_{region}", value, se=np.sqrt(noise / den)))
        for c in TENSOR:
            scale = np.abs(t[c])
            rel = np.sqrt(np.mean((d[c] / scale) ** 2))
            rows.append(_row(f"TcTcs_{c}_{region}", rel, se=np.sqrt(np.mean((e[c] / scale) ** 2))))
    return rows


def _finish(df: pd.DataFrame) -> pd.DataFrame:
    """Targets, tolerances, z, status and resolve factor from value and se."""
    spec = df["check"].map(CHECKS)
    w = df["window"].to_numpy()

    def applies(c, x):  # per-run checks (window NaN) always apply
        return isinstance(c, Check) and (np.isnan(x) or c.min_window <= x <= c.max_window)

    has = np.array([applies(c, x) for c, x in zip(spec, w, strict=True)], dtype=bool)
    df["target"] = [c.target if isinstance(c, Check) else np.nan for c in spec]
    df["tolerance"] = [c.tolerance if isinstance(c, Check) else np.nan for c in spec]
    with np.errstate(divide="ignore", invalid="ignore"):
        df["z"] = (df["value"] - df["target"]) / df["se"]
    df["k_sigma"] = stats.k_sigma(df["n_seeds"], df["se_source"] == "scatter")
    st = stats.status(df["value"], df["se"], df["target"], df["tolerance"], df["k_sigma"])
    df["status"] = np.where(has, st, None)
    rf = stats.resolve_factor(df["value"], df["se"], df["target"], df["tolerance"],
                              df["k_sigma"])  # fmt: skip
    df["resolve_factor"] = np.where(has, rf, np.nan)
    return df


def run_checks(series: pd.DataFrame, profiles: pd.DataFrame, walls: dict,
               regions: Regions | None = None) -> pd.DataFrame:  # fmt: skip
    """The ``stat = run`` rows: every check of every run, window and method.

    ``series``: concatenated :func:`~granflow.study.series.region_series` of the runs with the
    columns ``V_top, seed, y_top, L_x, P0, dy, F_top_x, contact_power``; ``profiles``: the
    study profile table (its ``run`` rows are used); ``walls``: ``{(V_top, seed):
    wall_summary(...)}``.
    """
    regions = regions or Regions()
    need = ["V_top", "seed", "window", "method", "kernel", "region", "snapshot", "y_top", "L_x",
            "P0", "dy", "F_top_x", "contact_power", "n_points"]  # fmt: skip
    require_columns(series, need, "series")
    rows = []
    for (v_top, seed, kernel), run in series.groupby(["V_top", "seed", "kernel"], sort=True):
        wall = walls[(v_top, seed)]
        y_top, p0 = float(run["y_top"].iloc[0]), float(run["P0"].iloc[0])
        n_snap = int(run["snapshot"].nunique())
        key = {"V_top": v_top, "seed": seed, "kernel": kernel, "n_snapshots": n_snap}
        by = {(w, m): _series_of(g) for (w, m), g in run.groupby(["window", "method"])}
        first = next(iter(by.values()))
        for r in _run_checks(first, v_top, wall):
            rows.append({**key, "window": np.nan, "method": RUN_METHOD, **r})
        sel = (profiles["stat"] == "run") & (profiles["V_top"] == v_top)
        prof_run = profiles[sel & (profiles["seed"] == seed) & (profiles["kernel"] == kernel)]
        for (W, method), R in by.items():
            base = {**key, "window": W, "method": method}
            out = _profile_checks(R, W, method, kernel, p0, y_top, v_top, wall)
            p = prof_run[(np.isclose(prof_run["window"], W)) & (prof_run["method"] == method)]
            if len(p):
                out += _pointwise_tc_tcs(p.sort_values("y"), regions, W)
            if method == "babic" and (W, "artoni") in by:
                out += _babic_checks(R, by[(W, "artoni")])
            rows += [{**base, **r} for r in out]
    df = pd.DataFrame(rows)
    df["stat"], df["n_seeds"], df["se_blocking"] = "run", 1, df["se"]
    df["se_source"] = "blocking"
    return df


def ensemble_checks(runs: pd.DataFrame) -> pd.DataFrame:
    """The ``stat = mean`` rows: per V_top, window, method, kernel and check, the mean over
    seeds and its error (:func:`granflow.study.stats.seed_mean_error`: the runs' pooled
    blocking errors ``sqrt(sum se^2) / n_seeds`` where the seed scatter agrees with them,
    else the scatter ``std / sqrt(n_seeds)``; NaN with one seed), ``se_source`` naming which,
    and ``se_blocking`` (the pooled one) beside it."""
    keys = ["V_top", "window", "method", "kernel", "check", "kind"]
    g = runs.assign(se2=runs["se"] ** 2).groupby(keys, sort=True, dropna=False)
    out = g.agg(value=("value", "mean"), sd=("value", "std"), n_seeds=("seed", "nunique"),
                se2=("se2", "sum"), n_snapshots=("n_snapshots", "min"),
                alpha=("alpha", "mean")).reset_index()  # fmt: skip
    n = out["n_seeds"].to_numpy(float)
    out["se_blocking"] = np.sqrt(out["se2"]) / n
    out["se"], out["se_source"] = stats.seed_mean_error(out["sd"], out["se_blocking"], n)
    return out.drop(columns=["sd", "se2"]).assign(seed=-1, stat="mean")


def dissipation_checks(series, profiles, walls, regions: Regions | None = None) -> pd.DataFrame:
    """The checks table: ``run`` rows and seed-ensemble ``mean`` rows (module doc)."""
    runs = run_checks(series, profiles, walls, regions)
    table = pd.concat([runs, ensemble_checks(runs)], ignore_index=True)
    table = _finish(table)
    table["seed"] = table["seed"].astype("int64")
    table["n_seeds"] = table["n_seeds"].astype("int64")
    order = ["stat", "V_top", "seed", "method", "window", "check"]
    return table[COLUMNS].sort_values(order, ignore_index=True, na_position="first")


def wide(checks: pd.DataFrame, column: str = "value") -> pd.DataFrame:
    """One row per ``V_top, seed, window, method, kernel, stat``, one column per check."""
    idx = GROUP + ["stat"]
    c = checks.assign(window=checks["window"].fillna(-1.0))
    return c.pivot_table(index=idx, columns="check", values=column, aggfunc="first")
