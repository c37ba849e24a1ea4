r"""Coarse-grained profiles of every field of Artoni & Richard (2015), with blocking errors.

:func:`average` takes a run directory read by :func:`granflow.rundir.read_run` and returns one
row per grid point :math:`y_k = k\,\Delta y`, window :math:`W`, kernel and method.

Weights (:mod:`granflow.cg.weights`): :math:`w_p = \phi_W(y_p - y)/L_x`, :math:`w^F_{pq}` the
exact mean of :math:`w` along the branch, :math:`w^S_{pq} = (w_p + w_q)/2`. Sums run over the
flowing disks (``kind`` 0) for particle terms and over every contact that involves at least one
flowing disk for contact terms, with its whole branch vector
:math:`\vec l_{pq} = \vec x_q - \vec x_p` and :math:`\vec f_{pq}` the force on :math:`p` by
:math:`q` (each contact once, the paper's :math:`\sum_p\sum_{q>p}`).

**Time average.** Every sum :math:`A` below is computed per snapshot :math:`s` on the grid
(:math:`A_s(y)`), then averaged, :math:`\bar A = \frac1S\sum_s A_s`. A field that is a function of
several sums is that function of the time means (e.g. :math:`\bar v_x = \overline{\rho v_x} /
\bar\rho`, a ratio of time means). Its standard error ``<name>_se`` is the blocking error
(:mod:`granflow.cg.blocking`) of the *linearised* series
:math:`F'_s = \sum_j \partial F/\partial \bar A_j\,(A_{j,s} - \bar A_j)`, computed exactly by a
complex step, :math:`F'_s = \mathrm{Im}\,F(\bar A + i h (A_s - \bar A))/h`, :math:`h=10^{-30}`
(:func:`granflow._stats.complex_step`).
The pass-1 profile used in pass 2 is treated as exact (its error is not propagated).

**Pass 1** (method-independent):

.. math::

    \rho = \sum_p w_p m_p, \quad \nu = \sum_p w_p \pi r_p^2, \quad
    \rho\bar{\vec v} = \sum_p w_p m_p \vec v_p, \quad
    \rho X_y = \sum_p w_p m_p (y_p - y), \quad
    \rho D_y^2 = \sum_p w_p m_p (y_p - y)^2

(``rho``, ``nu``, ``vx``, ``vy``, ``Xy``, ``Dy``; appendix A, appendix B). ``dvx_dy`` is the
central difference of the time-averaged ``vx`` profile, :math:`(\bar v_x(y_{k+1}) -
\bar v_x(y_{k-1}))/(2\Delta y)`, one-sided at the grid ends. Contact stresses (Eq. (9) [tc] and
:math:`T^{c*}`, Eq. (21)), :math:`T_{ij} = \sum w\, l_i f_j`:
``Tc_ij`` with :math:`w^F`, ``Tcs_ij`` with :math:`w^S`.

**Pass 2** measures fluctuations against the pass-1 time-averaged profile
:math:`\bar{\vec v}(y)` of the same window:
``babic`` :math:`\tilde{\vec v}_p = \vec v_p - \bar{\vec v}(y)` (window centre);
``artoni`` :math:`\tilde{\vec v}_p = \vec v_p - \bar{\vec v}(y_p)` (linear interpolation of the
grid profile at the disk centre, constant beyond the grid ends). Grid points where
:math:`\rho = 0` (no flowing disk ever in the window) take the nearest non-empty value for this
purpose. **Wall disks** enter contact terms with their own (prescribed) velocity and the same rule:
:math:`\tilde{\vec v}_q = \vec v_q - \bar{\vec v}(y)` or :math:`\vec v_q - \bar{\vec v}(y_q)`;
then Babic's :math:`\gamma^k` is exactly the contact power
:math:`-\sum w^S \vec f\cdot(\vec v_p - \vec v_q)`, and the paper's
:math:`\gamma^k + \gamma^\gamma` equals it up to the curvature of :math:`\bar v(y)`.

.. math::

    T^k = -\sum_p w_p m_p \tilde{\vec v}_p\tilde{\vec v}_p \ \text{(Eq. (10) [tk])}, \quad
    \rho\varepsilon_T = \tfrac12\sum_p w_p m_p |\tilde{\vec v}_p|^2 \ \text{(Eq. (15))},

    \vec q^k = -\tfrac12\sum_p w_p m_p |\tilde{\vec v}_p|^2 \tilde{\vec v}_p, \quad
    \vec q^c = \tfrac12\sum w^F_{pq}\, \vec f_{pq}\cdot(\tilde{\vec v}_p + \tilde{\vec v}_q)\,
    \vec l_{pq}, \quad
    \gamma^k = -\sum w^S_{pq}\, \vec f_{pq}\cdot(\tilde{\vec v}_p - \tilde{\vec v}_q)

(appendix A; equation numbers are the paper's printed ones). With the fully developed flow of
section III the velocity gradient is
:math:`(\nabla\bar{\vec v})_{yx} = \partial_y\bar v_x` only (``dvx_dy``; :math:`\partial_y \bar v_y`
is not used). With :math:`T^\dagger:\nabla\bar v = \sum_{ij} T_{ij}\,\partial_i \bar v_j`:

.. math::

    T^\gamma_{xx} = -\rho (D_y\partial_y\bar v_x)^2 \ \text{(Eq. (24) [Tgxx])}, \quad
    \rho E^\gamma_T = \tfrac12 \rho (D_y\partial_y\bar v_x)^2, \quad
    \rho E_T = \tfrac12\rho|\bar{\vec v}|^2,

    \gamma^\gamma = T^{c*}_{yx}\partial_y\bar v_x \ \text{(Eq. (20), = Eq. (18))}, \quad
    P^c = T^c_{yx}\partial_y\bar v_x, \quad P^k = T^k_{xy}\partial_y\bar v_x,

    \text{balance}_k = P^k + \partial_y(q^k_y + q^c_y) - \gamma^k \ \text{(residual of Eq.
    (29) [fluc1D3b])}.

Totals: :math:`T = T^c + T^k`, the stress of the 1D momentum balance, Eq. (26) [mom1D2]
(``T_xx = Tc_xx + Tk_xx``, ``T_xy = Tc_xy + Tk_xy``, ``T_yx = Tc_yx + Tk_xy``,
``T_yy = Tc_yy + Tk_yy``); :math:`T^\gamma` (only ``Tg_xx``) does no work and drops out of it.
For ``babic``, ``Tk_xx`` already holds :math:`-\rho D_y^2 (\partial_y\bar v_x)^2` to leading
order, so ``Tg_xx`` is not added again. In plane shear :math:`\partial_y T_{yx} = 0` makes
``T_yx`` the uniform shear component; ``Tc_asym = Tc_xy - Tc_yx`` (the torque density) and
``dTcs_ij = Tc_ij - Tcs_ij`` (the paper's :math:`T^c - T^{c*}`) are given with their own
errors.
Stresses are Cauchy stresses, tension positive (a compressed contact has
:math:`\vec l\vec f` negative-definite).

**3D runs** (spheres, ``run.dimension == 3``; docs/cg.md "3D runs"): the same formulas with
vectors of three components, weights per unit volume :math:`w_p = \phi_W(y_p - y)/(L_x L_z)`,
:math:`\nu` counting :math:`\tfrac43\pi r_p^3`; the gradient terms use
:math:`g = (\partial_y\bar v_x, 0, \partial_y\bar v_z)` (``dvx_dy``, ``dvz_dy``):
:math:`T^\gamma_{ij} = -\rho D_y^2 g_i g_j` (``Tg_xx``, ``Tg_xz``, ``Tg_zz``),
:math:`\rho E^\gamma = \tfrac12\rho D_y^2|g|^2`, :math:`\gamma^\gamma = T^{c*}_{yj} g_j`,
:math:`P^c = T^c_{yj} g_j`, :math:`P^k = T^k_{yj} g_j`; all 9 ``Tc``, ``Tcs``, ``T``, ``dTcs``
components, the 6 of ``Tk``, ``Tc_asym`` (xy) with ``Tc_asym_xz``, ``Tc_asym_yz``
(:data:`FIELDS_3D`). A 2D run is the plane z = 0: :func:`derive` adds the z terms only for sums
that have ``pz``, the kernels only with ``dim3``, so the 2D table is unchanged.
"""

import numpy as np
import pandas as pd

from granflow._stats import complex_step
from granflow.cg import kernels as K
from granflow.cg.blocking import block_se
from granflow.cg.grid import (
    check_distinct,
    check_grid_memory,
    check_methods,
    check_run,
    check_window,
    grid,
)
from granflow.cg.weights import kernel_code
from granflow.rundir import ContactEnergy, Run, with_run_parameters

#: the field columns of :func:`average`, in output order
FIELDS = (
    "rho", "nu", "vx", "vy", "dvx_dy", "Xy", "Dy",
    "Tc_xx", "Tc_xy", "Tc_yx", "Tc_yy", "Tcs_xx", "Tcs_xy", "Tcs_yx", "Tcs_yy",
    "Tk_xx", "Tk_xy", "Tk_yy", "Tg_xx", "T_xx", "T_xy", "T_yx", "T_yy",
    "Tc_asym", "dTcs_xx", "dTcs_xy", "dTcs_yx", "dTcs_yy",
    "E_mean", "E_gamma", "eps", "qk_x", "qk_y", "qc_x", "qc_y",
    "gamma_k", "gamma_gamma", "power_c", "power_k", "balance_k",
)  # fmt: skip

#: the dissipation fields, after :data:`FIELDS` for runs with the contacts' energy terms
#: (:data:`granflow.schema.CONTACT_ENERGY_COLUMNS`; see the module doc)
ENERGY_FIELDS = ("D", "D_n", "D_t", "D_slip", "E_el", "E_el_t", "gamma_minus_D")


def _tensor(prefix, axes, pairs=None):
    return tuple(f"{prefix}_{i}{j}" for i in axes for j in axes if pairs is None or i <= j)


#: the field columns of :func:`average` for a 3D run: the 2D names extended to z (docs/cg.md)
FIELDS_3D = (
    "rho", "nu", "vx", "vy", "vz", "dvx_dy", "dvz_dy", "Xy", "Dy",
    *_tensor("Tc", "xyz"), *_tensor("Tcs", "xyz"), *_tensor("Tk", "xyz", "sym"),
    "Tg_xx", "Tg_xz", "Tg_zz", *_tensor("T", "xyz"),
    "Tc_asym", "Tc_asym_xz", "Tc_asym_yz", *_tensor("dTcs", "xyz"),
    "E_mean", "E_gamma", "eps", "qk_x", "qk_y", "qk_z", "qc_x", "qc_y", "qc_z",
    "gamma_k", "gamma_gamma", "power_c", "power_k", "balance_k",
)  # fmt: skip


#: the energy argument of the kernels for a run without the energy columns
NO_ENERGY = ContactEnergy(*(np.zeros(0) for _ in ContactEnergy._fields))


def fields_of(a: dict) -> tuple:
    """The field names :func:`derive` gives for the sums ``a`` (3D if they have ``pz``)."""
    base = FIELDS_3D if "pz" in a else FIELDS
    return base + ENERGY_FIELDS if "D_n" in a else base


def ddy(f: np.ndarray, dy: float) -> np.ndarray:
    """Derivative along the last axis: central differences, one-sided at the ends."""
    g = np.empty_like(f)
    if f.shape[-1] < 2:
        g[...] = np.nan
        return g
    g[..., 1:-1] = (f[..., 2:] - f[..., :-2]) / (2.0 * dy)
    g[..., 0] = (f[..., 1] - f[..., 0]) / dy
    g[..., -1] = (f[..., -1] - f[..., -2]) / dy
    return g


def derive(a: dict, dy: float, method: str = "artoni") -> dict:
    """All fields from the (time-averaged) sums ``a`` (real or complex arrays, last axis y) of
    the fluctuation ``method``. One set of formulas for both dimensions: a 3D run (sums with
    ``pz``) adds the z terms to each, a 2D run is the plane z = 0 (its fields the 2D names)."""
    three = "pz" in a
    ax = "xyz" if three else "xy"
    m0, m2 = a["m0"], a["m2"]
    with np.errstate(divide="ignore", invalid="ignore"):
        vx = a["px"] / m0
        vy = a["py"] / m0
        g = ddy(vx, dy)
        f = {"rho": m0, "nu": a["area"], "vx": vx, "vy": vy, "dvx_dy": g}
        if three:
            f["vz"] = a["pz"] / m0
            gz = f["dvz_dy"] = ddy(f["vz"], dy)
        f["Xy"] = a["m1"] / m0
        f["Dy"] = np.sqrt(m2 / m0)
        for i in ax:
            for j in ax:
                f[f"Tc_{i}{j}"] = a[f"Tc_{i}{j}"]
                f[f"Tcs_{i}{j}"] = a[f"Tcs_{i}{j}"]
                if i <= j:
                    f[f"Tk_{i}{j}"] = -a[f"K{i}{j}"]
        f["Tg_xx"] = -m2 * g * g
        if three:
            f["Tg_xz"] = -m2 * g * gz
            f["Tg_zz"] = -m2 * gz * gz
        for i in ax:
            for j in ax:
                f[f"T_{i}{j}"] = f[f"Tc_{i}{j}"] + f[f"Tk_{min(i, j)}{max(i, j)}"]
                f[f"dTcs_{i}{j}"] = f[f"Tc_{i}{j}"] - f[f"Tcs_{i}{j}"]
        f["Tc_asym"] = f["Tc_xy"] - f["Tc_yx"]
        e = a["px"] * a["px"] + a["py"] * a["py"]
        ksum = a["Kxx"] + a["Kyy"]
        f["E_gamma"] = 0.5 * m2 * g * g
        f["gamma_gamma"] = f["Tcs_yx"] * g
        f["power_c"] = f["Tc_yx"] * g
        f["power_k"] = f["Tk_xy"] * g
        if three:
            f["Tc_asym_xz"] = f["Tc_xz"] - f["Tc_zx"]
            f["Tc_asym_yz"] = f["Tc_yz"] - f["Tc_zy"]
            e = e + a["pz"] * a["pz"]
            ksum = ksum + a["Kzz"]
            f["E_gamma"] = f["E_gamma"] + 0.5 * m2 * gz * gz
            f["gamma_gamma"] = f["gamma_gamma"] + f["Tcs_yz"] * gz
            f["power_c"] = f["power_c"] + f["Tc_yz"] * gz
            f["power_k"] = f["power_k"] + f["Tk_yz"] * gz
        f["E_mean"] = 0.5 * e / m0
        f["eps"] = 0.5 * ksum
        for i in ax:
            f[f"qk_{i}"] = a[f"qk_{i}"]
            f[f"qc_{i}"] = a[f"qc_{i}"]
        f["gamma_k"] = a["gamma_k"]
        f["balance_k"] = f["power_k"] + ddy(a["qk_y"] + a["qc_y"], dy) - a["gamma_k"]
        if "D_n" in a:
            f["D_n"], f["D_t"], f["D_slip"] = a["D_n"], a["D_t"], a["D_slip"]
            f["D"] = a["D_n"] + a["D_t"] + a["D_slip"]
            f["E_el"] = a["E_n"] + a["E_t"]
            f["E_el_t"] = a["E_t"]
            conversion = a["gamma_k"] if method == "babic" else a["gamma_k"] + f["gamma_gamma"]
            f["gamma_minus_D"] = conversion - f["D"]
    return {name: f[name] for name in fields_of(a)}


def _fill_nearest(v: np.ndarray) -> np.ndarray:
    ok = np.isfinite(v)
    if ok.all() or not ok.any():
        return np.where(ok, v, 0.0)
    idx = np.flatnonzero(ok)
    pos = np.arange(len(v))
    j = np.clip(np.searchsorted(idx, pos), 1, len(idx) - 1)
    left, right = idx[j - 1], idx[j]
    near = np.where(pos - left <= right - pos, left, right)
    near = np.where(pos < idx[0], idx[0], np.where(pos > idx[-1], idx[-1], near))
    return np.ascontiguousarray(v[near])


def sums(run: Run, W: float, kernel: str, dy: float, methods) -> dict:
    """Per-snapshot sums on the grid for one window: ``{method: {name: (S, ny) array}}``."""
    return window_sums(lambda: [(run, 0)], run, [W], kernel, dy, methods)[float(W)]


def window_sums(chunks, run, windows, kernel: str, dy: float, methods) -> dict:
    """Per-snapshot sums of every window: ``{W: {method: {name: (S, ny) array}}}``, in two
    sweeps over ``chunks()`` (an iterable of ``(Run, index of its first snapshot)`` covering
    the snapshots of ``run`` in order: one in-memory run, or :class:`granflow.cg.stream.
    SnapshotChunks`): pass 1 of every window, then pass 2 against its time-averaged profile.
    A snapshot's sums do not depend on the chunk that holds it."""
    code = kernel_code(kernel)
    y0, ny = grid(run, dy)
    S = run.n_snapshots
    dim3 = run.dimension == 3
    inv_a = 1.0 / (run.L_x * run.L_z) if dim3 else 1.0 / run.L_x
    P1, C1, P2, C2 = K.columns(run.dimension)
    n_e = len(K.E1) if _has_energy(run) else 0
    windows = [float(W) for W in windows]
    out1 = {W: (K.zeros(S, ny, len(P1)), K.zeros(S, ny, len(C1)), K.zeros(S, ny, n_e))
            for W in windows}  # fmt: skip
    for part, s0 in chunks():
        s1 = s0 + part.n_snapshots
        energy = part.energy if n_e else NO_ENERGY
        for W in windows:
            nbuf = K.buffer_size(part.arrays.ly, W, dy)
            outp, outc, oute = (o[s0:s1] for o in out1[W])
            K._pass1(part.arrays, energy, y0, dy, W, code, inv_a, nbuf, dim3, outp, outc, oute)
    vbar, base = {}, {}
    for W in windows:
        outp, outc, oute = out1[W]
        b = {n: outp[:, :, j] for j, n in enumerate(P1)}
        b.update({n: outc[:, :, j] for j, n in enumerate(C1)})
        b.update({n: oute[:, :, j] for j, n in enumerate(K.E1) if n_e})
        base[W] = b
        m0 = b["m0"].mean(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            vb = [_fill_nearest(b[p].mean(axis=0) / m0) for p in ("px", "py", "pz") if p in b]
        vbar[W] = (vb[0], vb[1], vb[2] if dim3 else vb[0])  # vbz not read in 2D
    out2 = {(W, m): (K.zeros(S, ny, len(P2)), K.zeros(S, ny, len(C2)))
            for W in windows for m in methods}  # fmt: skip
    for part, s0 in chunks():
        s1 = s0 + part.n_snapshots
        for W in windows:
            nbuf = K.buffer_size(part.arrays.ly, W, dy)
            for method in methods:
                o2, oc2 = (o[s0:s1] for o in out2[W, method])
                K._pass2(part.arrays, y0, dy, W, code, inv_a, nbuf, *vbar[W], K.METHODS[method],
                         dim3, o2, oc2)  # fmt: skip
    result = {}
    for W in windows:
        result[W] = {}
        for method in methods:
            o2, oc2 = out2[W, method]
            d = dict(base[W])
            d.update({n: o2[:, :, j] for j, n in enumerate(P2)})
            d.update({n: oc2[:, :, j] for j, n in enumerate(C2)})
            result[W][method] = d
    return result


def _has_energy(run) -> bool:
    return run.energy is not None


def linearised(series: dict, dy: float, method: str) -> tuple[dict, dict]:
    """Time-averaged fields ``F`` (per y) and their linearised per-snapshot series ``F'_s``
    (shape ``(S, ny)``, time mean zero) of one ``method``, see the module doc."""
    means = {k: v.mean(axis=0) for k, v in series.items()}
    values = derive(means, dy, method)
    lin = complex_step(lambda a: derive(a, dy, method), means, series)
    return {k: np.real(v) for k, v in values.items()}, lin


def fields_with_errors(series: dict, dy: float, method: str) -> tuple[dict, dict, dict]:
    """Time-averaged fields, blocking standard errors and chosen block levels (per y)."""
    values, lin = linearised(series, dy, method)
    se, level = {}, {}
    for name in values:
        se[name], level[name] = block_se(lin[name])
    return values, se, level


def bytes_per_grid_point(n_methods: int, energy: bool = False, dimension: int = 2) -> int:
    """Memory of :func:`average` per grid point and snapshot, for one window: the kernels' sums
    (14 + 8 per method, float64; 5 more with the contacts' energy terms; 3D: 26 + 13 per method)
    and the complex-step error propagation of one method (~100 complex arrays, ~10 more for the
    energy fields; 3D ~2.5 times more: its fields); measured 910-950 B with 2 methods (2D,
    S = 64, ny = 4001 and 8001)."""
    P1, C1, P2, C2 = K.columns(dimension)
    n_sums = len(P1) + len(C1) + n_methods * (len(P2) + len(C2))
    extra = 0 if dimension == 2 else 1200
    if energy:
        return 8 * (n_sums + len(K.E1)) + 960 + extra
    return 8 * n_sums + 800 + extra


def average(run, windows=(1, 2, 5), methods=("babic", "artoni"), kernel="heaviside",
            dy=0.1) -> pd.DataFrame:  # fmt: skip
    """Coarse-grained profiles of a run directory (see the module doc for every field).

    Parameters
    ----------
    run : :class:`~granflow.rundir.Run`
        A run directory read and validated by :func:`granflow.rundir.read_run`, or a
        :class:`granflow.cg.stream.SnapshotChunks` (a large run read by snapshot chunks, in two
        sweeps: the same table in bounded memory).
    windows : full widths W of the weighting function (units of d).
    methods : ``"babic"`` and/or ``"artoni"`` (fluctuation decomposition of pass 2).
    kernel : ``"heaviside"`` (default), ``"lucy"`` or ``"gaussian"``.
    dy : grid spacing.

    Returns a DataFrame with columns ``y, window, kernel, method, n_snapshots``, the
    :data:`FIELDS` (3D: :data:`FIELDS_3D`), their ``<name>_se`` and the scalar run parameters of
    run.json.
    """
    check_run(run)
    kernel_code(kernel)
    check_methods(methods)
    dy = float(dy)
    windows = [float(w) for w in windows]
    if not windows or not methods:
        raise ValueError("windows and methods: expected at least one of each")
    check_distinct("window", windows)
    for W in windows:
        check_window(run, W, dy)
    streamed = not isinstance(run, Run)
    per_point = bytes_per_grid_point(len(methods), run.energy is not None, run.dimension)
    if streamed:  # every window's sums are held through the two sweeps
        per_point += (len(windows) - 1) * (per_point - 800 - (run.dimension == 3) * 1200)
    check_grid_memory(run, dy, per_point, "the averaging")
    y0, ny = grid(run, dy)
    y = np.round(y0 + np.arange(ny) * dy, 10)
    if streamed:
        every = window_sums(run.chunks, run, windows, kernel, dy, methods)
    frames = []
    for W in windows:
        per_method = every.pop(W) if streamed else sums(run, W, kernel, dy, methods)
        for method, series in per_method.items():
            values, se, _ = fields_with_errors(series, dy, method)
            cols = {"y": y, "window": W, "kernel": kernel, "method": method,
                    "n_snapshots": run.n_snapshots}  # fmt: skip
            cols.update(values)
            cols.update({f"{k}_se": se[k] for k in values})
            frames.append(pd.DataFrame(cols))
    return with_run_parameters(pd.concat(frames, ignore_index=True), run.params)
