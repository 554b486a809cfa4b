"""PNG figures of a run (matplotlib, Agg backend).

:func:`all_figures` writes ``load_clamp_traces.png`` (length traces, FE solid, calibrated
surrogate dashed, velocity window shaded), ``force_velocity.png`` and ``power_velocity.png``
(FE points and Hill fits against the calibrated surrogate's), ``slack_test.png``,
``window_study.png`` and, given the bundle's section, ``bundle_stress_map.png`` (each
fibre's FE stress over the cross-section at the end of the velocity window).
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

log = logging.getLogger("workflows")

_COLOURS = {"fibre_fast": "tab:red", "fibre_slow": "tab:blue", "bundle": "tab:purple"}


def _plt():
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return plt


def _colour(level, i=0):
    return _COLOURS.get(level, f"C{i % 10}")


def _curve(fit, V, beyond=0.0):
    """Fitted stress at V; ``beyond`` (0 or NaN, i.e. not drawn) above the fit's Vmax."""
    P = fit.stress(V)
    return np.where(V <= fit.Vmax_L0_per_s, P, beyond)


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=120)
    tmp.replace(path)
    _plt().close(fig)
    return path


def _fit_label(f):
    return f"P0 {f.P0_kPa:.1f} kPa, Vmax {f.Vmax_L0_per_s:.3f} L0/s, kc {f.kc:.2f}"


def _power_label(f):
    return f"Vopt {f.Vopt_L0_per_s:.3f} L0/s, Pmax {_power_opt(f):.2f} kPa L0/s"


def _power_opt(f):
    return float(f.stress(f.Vopt_L0_per_s)) * f.Vopt_L0_per_s


def _compared(levels, ref, fits):
    """Per level, the reference model (FE if run) and, if present, the calibrated surrogate.

    Returns
    -------
    list of (level, colour, [model, ...]); the surrogate only where it has a fit.
    """
    out = []
    for i, lev in enumerate(levels):
        ms = [ref[lev]] + (["surrogate"] if ref[lev] != "surrogate" and (lev, "surrogate") in fits else [])
        out.append((lev, _colour(lev, i), ms))
    return out


def _series_style(model):
    """Marker and fit-line style of a model: the reference as open circles with a broad pale
    line, the surrogate as crosses with a thin dashed line on top (visible where they agree)."""
    if model == "surrogate":
        return dict(marker="x", ms=5, mew=1.2, ls="none"), dict(ls="--", lw=1.2, alpha=1.0)
    return dict(marker="o", ms=7, mfc="none", mew=1.3, ls="none"), dict(ls="-", lw=3.2, alpha=0.35)


def _handle(colour, model):
    """Legend proxy combining a model's point marker and fit line."""
    from matplotlib.lines import Line2D
    pt, ln = _series_style(model)
    return Line2D([], [], color=colour, marker=pt["marker"], ms=pt["ms"], mew=pt["mew"],
                  mfc=pt.get("mfc", colour), ls=ln["ls"], lw=ln["lw"], alpha=max(ln["alpha"], 0.6))


def _model_name(model):
    return {"fe": "FE", "surrogate": "surrogate", "multi_hill": "multi-Hill"}.get(model, model)


def _vmax(fits, series):
    vs = [fits[(lev, m)].Vmax_L0_per_s for lev, _, ms in series for m in ms if (lev, m) in fits]
    return 1.05 * max(vs) if vs else 1.0


def _weighted_mean_fit(fits, models, ref):
    """Area weights (fast, slow: their shares of the bundle's total area, fibres and any ECM)
    and the two fibres' fits, or None without them."""
    ff, fs = fits.get(("fibre_fast", ref.get("fibre_fast"))), fits.get(("fibre_slow", ref.get("fibre_slow")))
    hb = models.get("bundle")
    if ff is None or fs is None or hb is None or not set(hb.names) >= {"fast", "slow"}:
        return None
    phi = dict(zip(hb.names, hb.phi))
    tot = phi["fast"] + phi["slow"]
    fibres = 1.0 - hb.ecm_area_fraction              # the ECM carries no active stress
    return fibres * phi["fast"] / tot, fibres * phi["slow"] / tot, ff, fs


def _mean_curve(mean, V):
    """Area-weighted mean stress of the fast and slow fits; NaN above both Vmax."""
    w_f, w_s, ff, fs = mean
    P = w_f * _curve(ff, V) + w_s * _curve(fs, V)
    return np.where(V <= max(ff.Vmax_L0_per_s, fs.Vmax_L0_per_s), P, np.nan)


def _finish_velocity_plot(fig, ax, path, ylabel, title, handles, labels):
    """Axes from 0 against shortening velocity, labels, legend right of the axes; save."""
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("shortening velocity V (L0/s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.25)
    fig.legend(handles, labels, loc="outside right upper", fontsize=7, frameon=False)
    return _save(fig, path)


def _velocity_plot(fv, fits, models, ref, power):
    """A figure with the points and fits of every compared (level, model) and the area-weighted
    mean of the fast and slow fits, as stress (``power`` False) or power P V; returns
    ``(fig, ax, series, handles, labels)`` (series: :func:`_compared`, for the caller's markers)."""
    from matplotlib.lines import Line2D
    fig, ax = _plt().subplots(figsize=(10.0, 4.8), layout="constrained")
    series = _compared(list(models), ref, fits)
    V = np.linspace(0.0, _vmax(fits, series), 300)
    handles, labels = [], []
    for lev, c, ms in series:
        for m in ms:
            pt, ln = _series_style(m)
            sel = fv[(fv.level == lev) & (fv.model == m)]
            ax.plot(sel.velocity_L0_per_s, sel.stress_kPa * (sel.velocity_L0_per_s if power else 1.0),
                    color=c, **pt)
            f = fits.get((lev, m))
            if f is not None:
                ax.plot(V, _curve(f, V, np.nan) * (V if power else 1.0), color=c, **ln)
            handles.append(_handle(c, m))
            lab = (_power_label if power else _fit_label)(f) if f is not None else ""
            labels.append(f"{lev} {_model_name(m)}" + (f" fit: {lab}" if lab else ""))
    mean = _weighted_mean_fit(fits, models, ref)
    if mean is not None:
        ax.plot(V, _mean_curve(mean, V) * (V if power else 1.0), "k:", lw=1.5)
        handles.append(Line2D([], [], color="k", ls=":", lw=1.5))
        ecm = models["bundle"].ecm_area_fraction
        labels.append(f"mean of fast and slow fits\n(area-weighted, {100 * mean[1] / (1.0 - ecm):.1f} % slow"
                      + (f", {100 * ecm:.1f} % ECM)" if ecm else ")"))
    return fig, ax, series, handles, labels


def force_velocity(path, fv, fits, models, ref, P_iso):
    """Force-velocity points and Hill fits of the reference model (FE) and the calibrated
    surrogate per level, with the area-weighted mean of the fast and slow fibres' fits.

    Parameters
    ----------
    path : output PNG
    fv : fv_points table (level, model, velocity_L0_per_s, stress_kPa)
    fits : {(level, model): HillFit}
    models : {level: HillBundle}; ``models["bundle"]`` gives the area fractions
    ref : {level: reference model name}
    P_iso : {(level, model): isometric stress, kPa}

    Returns
    -------
    Path of the written PNG.
    """
    from matplotlib.lines import Line2D
    fig, ax, series, handles, labels = _velocity_plot(fv, fits, models, ref, power=False)
    for lev, c, _ in series:
        if (lev, ref[lev]) in P_iso:
            ax.plot([0.0], [P_iso[(lev, ref[lev])]], "s", color=c, ms=5, clip_on=False)
    handles.append(Line2D([], [], color="0.3", marker="s", ls="none", ms=5))
    labels.append("isometric stress (V = 0)")
    return _finish_velocity_plot(fig, ax, path, "stress P (kPa)", "force-velocity", handles, labels)


def power_velocity(path, fv, fits, models, ref):
    """Power P*V against V: points and Hill fits of the reference model (FE) and the
    calibrated surrogate per level, stars at the optimum of the reference fit.

    Parameters
    ----------
    path, fv, fits, models, ref : as in :func:`force_velocity`

    Returns
    -------
    Path of the written PNG.
    """
    from matplotlib.lines import Line2D
    fig, ax, series, handles, labels = _velocity_plot(fv, fits, models, ref, power=True)
    for lev, c, _ in series:
        f = fits.get((lev, ref[lev]))
        if f is not None:
            ax.plot([f.Vopt_L0_per_s], [_power_opt(f)], "*", color=c, ms=13, mec="k", mew=0.5, zorder=5)
            ax.axvline(f.Vopt_L0_per_s, color=c, ls=":", lw=0.8)
    handles.append(Line2D([], [], color="0.5", marker="*", mec="k", mew=0.5, ls="none", ms=11))
    labels.append(f"optimum of the {_model_name(ref[series[0][0]]) if series else ''} fit")
    return _finish_velocity_plot(fig, ax, path, "power P V (kPa L0/s)", "power-velocity", handles, labels)


def _windows(fv, level, model):
    """{load_fraction: (t_start_s, t_end_s)} of the velocity windows of ``level``/``model``."""
    if fv is None or "window_start_s" not in getattr(fv, "columns", ()):
        return {}
    sel = fv[(fv.level == level) & (fv.model == model)]
    return {float(r.load_fraction): (float(r.window_start_s), float(r.window_end_s))
            for r in sel.itertuples() if np.isfinite(r.window_start_s) and np.isfinite(r.window_end_s)}


def _distinct(win, rel_tol=0.05):
    """True when the loads' windows differ by more than ``rel_tol`` of the longest window."""
    if len(win) < 2:
        return False
    a = np.array(list(win.values()))
    return bool(np.ptp(a, axis=0).max() > rel_tol * (a[:, 1] - a[:, 0]).max())


def _trace_models(traces, lev):
    """(solid, dashed) models of a level's traces: FE and the calibrated surrogate, with the
    multi-Hill model standing in for whichever is missing."""
    solid = "fe" if traces.get((lev, "fe")) else "multi_hill"
    dashed = next((m for m in ("surrogate", "multi_hill") if m != solid and traces.get((lev, m))), None)
    return solid, dashed


def _trace_panel(ax, traces, lev, win, cmap, norm):
    """One level's length traces (solid, dashed) coloured by load, its velocity window shaded."""
    solid, dashed = _trace_models(traces, lev)
    if win:
        t0, t1 = min(w[0] for w in win.values()), max(w[1] for w in win.values())
        ax.axvspan(1e3 * t0, 1e3 * t1, color="0.85", zorder=0, lw=0)
    distinct = _distinct(win)
    for model, style in ((solid, dict(ls="-", lw=2.6, alpha=0.55)), (dashed, dict(ls="--", lw=1.0))):
        for p, df in sorted(traces.get((lev, model)) or [], key=lambda x: x[0]):
            c = cmap(norm(p))
            ax.plot(df.time_s * 1e3, df.length_L0, color=c, **style)
            if model == solid and distinct and float(p) in win:
                t0, t1 = win[float(p)]
                s = (df.time_s >= t0) & (df.time_s <= t1)
                ax.plot(df.time_s[s] * 1e3, df.length_L0[s], "-", color=c, lw=5, alpha=0.35)
    ax.set_title(f"{lev}: {_model_name(solid)} (solid)" + (f", {_model_name(dashed)} (dashed)" if dashed else ""),
                 fontsize=9)
    ax.set_xlabel("time after release (ms)")
    ax.set_ylabel("length (L0)")
    ax.set_xlim(left=min(0.0, ax.get_xlim()[0]))


def _trace_legend(traces, levels, fv, ref):
    """Legend proxies of the trace panels: the solid and dashed models, the window(s)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    pairs = [_trace_models(traces, lev) for lev in levels]
    handles, labels = [], []
    styles = ((dict(ls="-", lw=2.6, alpha=0.55), "solid"), (dict(ls="--", lw=1.0), "dashed"))
    for k, (style, what) in enumerate(styles):
        names = sorted({_model_name(pr[k]).replace("surrogate", "calibrated surrogate") for pr in pairs if pr[k]})
        if names:
            handles.append(Line2D([], [], color="k", **style))
            labels.append(f"{' / '.join(names)} ({what})")
    wins = [_windows(fv, lev, (ref or {}).get(lev) or pr[0]) for lev, pr in zip(levels, pairs)]
    if any(wins):
        handles.append(Patch(color="0.85"))
        labels.append("velocity window")
    if any(_distinct(w) for w in wins):
        handles.append(Line2D([], [], color="0.4", lw=5, alpha=0.6))
        labels.append("each load's own window")
    return handles, labels


def load_clamp_traces(path, traces, levels, fv=None, ref=None):
    """Length traces of the load clamps, one panel per level: FE solid, calibrated surrogate
    dashed, colour = load fraction (colourbar), grey = the velocity window.

    Parameters
    ----------
    path : output PNG
    traces : {(level, model): [(load_fraction, DataFrame with time_s, length_L0)]}
    levels : levels to draw
    fv : fv_points table with window_start_s / window_end_s, or None (no windows)
    ref : {level: reference model} whose windows are shaded (default: the solid traces' model)

    Returns
    -------
    Path of the written PNG.
    """
    import matplotlib as mpl
    plt = _plt()
    loads = sorted({float(p) for (lev, _), tr in traces.items() if lev in levels for p, _ in tr or []})
    norm = mpl.colors.Normalize(min(loads, default=0.0), max(loads, default=1.0) + (len(loads) < 2))
    cmap = plt.get_cmap("viridis")
    fig, axes = plt.subplots(1, len(levels), figsize=(4.3 * len(levels) + 1.0, 4.0), squeeze=False,
                             layout="constrained")
    for ax, lev in zip(axes[0], levels):
        solid = (ref or {}).get(lev) or _trace_models(traces, lev)[0]
        _trace_panel(ax, traces, lev, _windows(fv, lev, solid), cmap, norm)
    fig.colorbar(mpl.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes[0].tolist(), label="load P / P0",
                 ticks=loads if len(loads) <= 8 else None, shrink=0.9)
    handles, labels = _trace_legend(traces, levels, fv, ref)
    fig.legend(handles, labels, loc="outside upper center", ncol=len(labels), fontsize=8, frameon=False)
    return _save(fig, path)


def _fibre_stresses(df, t, ids):
    """Each fibre's stress (kPa) in a trace at time ``t`` (interpolated), NaN where missing."""
    return np.array([np.interp(t, df.time_s, df[f"stress_kPa[{i}]"]) if f"stress_kPa[{i}]" in df.columns
                     else np.nan for i in ids])


def _map_loads(tr, n):
    """The lowest, middle and highest loads of a level's traces (all when there are <= n)."""
    loads = sorted(float(p) for p, _ in tr)
    if len(loads) <= n:
        return loads
    return sorted({loads[round(k * (len(loads) - 1) / (n - 1))] for k in range(n)})


def _outline_fibres(ax, section, x, y):
    """Fibre boundaries coloured by type (fast red, slow blue) and a type letter at each centroid."""
    for fid in section.fibre_ids:
        typ = section.fibre_types[int(fid)]
        c = _COLOURS.get(f"fibre_{typ}", "k")
        ax.contour(x, y, (section.labels == fid).astype(float), levels=[0.5], colors=[c], linewidths=1.6)


def _stress_panel(ax, section, values, norm, cmap):
    """A cross-section image coloured by each fibre's stress, fibres outlined by type and
    labelled with their stress (kPa)."""
    lab, px = section.labels, section.pixel_size_um
    lut = np.full(int(lab.max()) + 1, np.nan)
    lut[section.fibre_ids] = values
    img = np.ma.masked_invalid(lut[lab])
    ny, nx = lab.shape
    ax.imshow(img, origin="upper", extent=(0, nx * px, 0, ny * px), cmap=cmap, norm=norm,
              interpolation="nearest")
    _outline_fibres(ax, section, (np.arange(nx) + 0.5) * px, (ny - np.arange(ny) - 0.5) * px)
    for fid, v in zip(section.fibre_ids, values):
        cx, cy = section.centroid_um[int(fid)]
        typ = section.fibre_types[int(fid)]
        ax.text(cx, cy, f"{typ[0].upper()}\n{v:.0f}", ha="center", va="center", fontsize=6,
                color="w" if norm(v) < 0.5 else "k")
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")


def _type_means(section, values):
    """Area-weighted mean stress of each fibre type."""
    out = {}
    for t in section.types:
        ids = list(section.ids_of_type(t))
        w = np.array([section.area_um2[int(i)] for i in ids])
        v = np.array([values[list(section.fibre_ids).index(i)] for i in ids])
        out[t] = float((w * v).sum() / w.sum())
    return out


def bundle_stress_map(path, traces, fv, section, n_loads=3):
    """Fibre stress over the bundle cross-section at the lowest, middle and highest FE load:
    each fibre coloured by its ``stress_kPa[<id>]`` at the end of its load's velocity window
    (shared colourbar), outlined in its type's colour (fast red, slow blue).

    Parameters
    ----------
    path : output PNG
    traces : {(level, model): [(load_fraction, DataFrame)]}; uses ("bundle", "fe")
    fv : fv_points table (the FE bundle's window_end_s per load; else the trace end)
    section : :class:`fullfem.mesh.section.Section` of the FE bundle
    n_loads : number of loads shown

    Returns
    -------
    Path of the written PNG.
    """
    import matplotlib as mpl
    from matplotlib.lines import Line2D
    plt = _plt()
    tr = dict((float(p), df) for p, df in traces.get(("bundle", "fe")) or [])
    if not tr:
        raise ValueError("no FE bundle traces")
    win = _windows(fv, "bundle", "fe")
    loads = _map_loads(tr.items(), n_loads)
    t_end = {p: win[p][1] if p in win else float(tr[p].time_s.iloc[-1]) for p in loads}
    vals = {p: _fibre_stresses(tr[p], t_end[p], section.fibre_ids) for p in loads}
    allv = np.concatenate(list(vals.values()))
    norm = mpl.colors.Normalize(np.nanmin(allv), np.nanmax(allv))
    cmap = plt.get_cmap("viridis")
    fig, axes = plt.subplots(1, len(loads), figsize=(3.6 * len(loads) + 1.2, 4.3), squeeze=False,
                             layout="constrained")
    for ax, p in zip(axes[0], loads):
        _stress_panel(ax, section, vals[p], norm, cmap)
        mean = _type_means(section, vals[p])
        bundle = float(np.interp(t_end[p], tr[p].time_s, tr[p].stress_kPa)) if "stress_kPa" in tr[p] else np.nan
        ax.set_title(f"P/P0 = {p:g} at {1e3 * t_end[p]:.0f} ms: bundle {bundle:.1f} kPa\n"
                     + ", ".join(f"{t} {v:.1f}" for t, v in mean.items()) + " kPa", fontsize=8)
    fig.colorbar(mpl.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes[0].tolist(), label="fibre stress (kPa)",
                 shrink=0.85)
    handles = [Line2D([], [], color=_COLOURS.get(f"fibre_{t}", "k"), lw=1.6) for t in section.types]
    fig.legend(handles, [f"{t} fibre (outline, letter {t[0].upper()})" for t in section.types],
               loc="outside lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle("FE bundle: each fibre's stress at the end of the velocity window", fontsize=10)
    return _save(fig, path)


def slack(path, sl, slack_fit_rows):
    """Slack test: recovery time against the rapid shortening, with the fitted slack lines.

    Parameters
    ----------
    path : output PNG
    sl : slack table (level, model, dL_fraction, recovery_time_s)
    slack_fit_rows : slack-line fit rows (level, model, V0_L0_per_s, SE_extension_L0)

    Returns
    -------
    Path of the written PNG.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 4.4))
    fits = {(r["level"], r["model"]): r for r in slack_fit_rows}
    for i, ((lev, model), g) in enumerate(sl.groupby(["level", "model"], sort=False)):
        c = _colour(lev, i)
        mk, ls = ("o", "-") if model == "fe" else ("x", "--")
        ax.plot(100 * g.dL_fraction, g.recovery_time_s * 1e3, mk, color=c, label=f"{lev} {model}")
        r = fits.get((lev, model))
        if r is not None and r["V0_L0_per_s"] > 0:
            dL = np.linspace(max(r["SE_extension_L0"], 0.0), 1.05 * g.dL_fraction.max(), 50)
            ax.plot(100 * dL, (dL - r["SE_extension_L0"]) / r["V0_L0_per_s"] * 1e3, ls, color=c, lw=1,
                    label=f"  fit: V0 {r['V0_L0_per_s']:.3f} L0/s, SE ext. {100 * r['SE_extension_L0']:.2f} %")
    ax.set_xlabel("rapid shortening dL (% L0)")
    ax.set_ylabel("recovery time dt (ms)")
    ax.set_title("slack test: dL = SE extension + V0 dt", fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def window_study(path, ws):
    """Fitted k_c and Vmax of the bundle against the velocity window, per model.

    Parameters
    ----------
    path : output PNG
    ws : bundle_window_study table

    Returns
    -------
    Path of the written PNG.
    """
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    fixed = ws[ws.window != "after_transient"]
    for i, (model, g) in enumerate(fixed.groupby("model", sort=False)):
        mid = 1e3 * 0.5 * (g.window_start_s + g.window_end_s)
        half = 1e3 * 0.5 * (g.window_end_s - g.window_start_s)
        for ax, col in zip(axes, ("kc", "Vmax_L0_per_s")):
            ax.errorbar(mid + 2 * (i - 1), g[col], xerr=half, yerr=g[f"{col}_se"], fmt="o-", ms=4, capsize=2,
                        color=f"C{i}", label=model)
    for ax, lab in zip(axes, ("fitted k_c", "fitted Vmax (L0/s)")):
        ax.set_xlabel("velocity window after release (ms)")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle("bundle Hill fit against the velocity window (bars: window extent, +- 1 s.e.)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def all_figures(fig_dir: Path, fv, fits, traces, sl, slack_fit_rows, models, ref, P_iso, wstudy=None,
                section=None) -> list[Path]:
    """Write every figure of a run to ``fig_dir``; a failing figure is logged, never raised.

    Parameters
    ----------
    fig_dir : output folder
    fv : fv_points table
    fits : {(level, model): HillFit}
    traces : {(level, model): [(load_fraction, DataFrame)]}
    sl, slack_fit_rows : slack table and slack-line fit rows
    models : {level: HillBundle}
    ref : {level: reference model}
    P_iso : {(level, model): isometric stress, kPa}
    wstudy : bundle_window_study table, or None
    section : :class:`fullfem.mesh.section.Section` of the FE bundle, or None (no stress map)

    Returns
    -------
    list of the PNG paths written.
    """
    out = []
    steps = [("load_clamp_traces.png", lambda p: load_clamp_traces(p, traces, list(models), fv, ref)),
             ("force_velocity.png", lambda p: force_velocity(p, fv, fits, models, ref, P_iso)),
             ("power_velocity.png", lambda p: power_velocity(p, fv, fits, models, ref))]
    if len(sl):
        steps.append(("slack_test.png", lambda p: slack(p, sl, slack_fit_rows)))
    if wstudy is not None and len(wstudy):
        steps.append(("window_study.png", lambda p: window_study(p, wstudy)))
    if section is not None and traces.get(("bundle", "fe")):
        steps.append(("bundle_stress_map.png", lambda p: bundle_stress_map(p, traces, fv, section)))
    for name, fn in steps:
        try:
            out.append(fn(Path(fig_dir) / name))
        except Exception as e:  # noqa: BLE001  (a figure never sinks the run)
            log.warning("figure %s failed: %s", name, e)
    return out
