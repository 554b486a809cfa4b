"""PNG figures of a run (matplotlib, Agg backend)."""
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


def _curve(fit, V):
    P = fit.stress(V)
    return np.where(V <= fit.Vmax_L0_per_s, P, 0.0)


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=120)
    tmp.replace(path)
    _plt().close(fig)
    return path


def _finish_velocity_plot(fig, ax, path, ylabel, title, legend_size):
    """Axes from 0 against shortening velocity, labels, legend; save."""
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("shortening velocity V (L0/s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=legend_size)
    fig.tight_layout()
    return _save(fig, path)


def load_clamp_traces(path, traces, levels):
    plt = _plt()
    fig, axes = plt.subplots(1, len(levels), figsize=(4.2 * len(levels), 3.6), squeeze=False)
    for ax, lev in zip(axes[0], levels):
        tr = traces.get((lev, "fe")) or []
        ref = "fe" if tr else "multi_hill"
        cmap = plt.get_cmap("viridis")
        for model, ls in ((ref, "-"), ("multi_hill", "--")):
            if model == ref and ref == "multi_hill" and ls == "--":
                continue
            items = sorted(traces.get((lev, model)) or [], key=lambda x: x[0])
            for i, (p, df) in enumerate(items):
                c = cmap(i / max(1, len(items) - 1))
                ax.plot(df.time_s * 1e3, df.length_L0, ls, color=c, lw=1.2,
                        label=f"p = {p:g}" if ls == "-" else None)
        ax.set_title(f"{lev}: {ref} (solid)" + (", multi-Hill (dashed)" if ref == "fe" else ""), fontsize=9)
        ax.set_xlabel("time after release (ms)")
        ax.set_ylabel("length (L0)")
        ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return _save(fig, path)


def force_velocity(path, fv, fits, models, ref, P_iso):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    vmax = 0.0
    for i, lev in enumerate(models):
        m = ref[lev]
        sel = fv[(fv.level == lev) & (fv.model == m)]
        c = _colour(lev, i)
        ax.plot(sel.velocity_L0_per_s, sel.stress_kPa, "o", color=c, label=f"{lev} {m}")
        ax.plot([0.0], [P_iso[(lev, m)]], "s", color=c, ms=4)
        f = fits.get((lev, m))
        if f is not None:
            vmax = max(vmax, f.Vmax_L0_per_s)
        sm = fv[(fv.level == lev) & (fv.model == "multi_hill")]
        if m != "multi_hill":
            ax.plot(sm.velocity_L0_per_s, sm.stress_kPa, "x", color=c, ms=5, label=f"{lev} multi-Hill")
    V = np.linspace(0.0, 1.05 * vmax if vmax > 0 else 1.0, 300)
    for i, lev in enumerate(models):
        f = fits.get((lev, ref[lev]))
        if f is not None:
            ax.plot(V, _curve(f, V), "-", color=_colour(lev, i), lw=1,
                    label=f"fit {lev}: P0 {f.P0_kPa:.1f} kPa, Vmax {f.Vmax_L0_per_s:.3f} L0/s, kc {f.kc:.2f}")
    ff, fs = fits.get(("fibre_fast", ref.get("fibre_fast"))), fits.get(("fibre_slow", ref.get("fibre_slow")))
    hb = models.get("bundle")
    if ff is not None and fs is not None and hb is not None and set(hb.names) >= {"fast", "slow"}:
        phi = dict(zip(hb.names, hb.phi))
        w_f, w_s = phi["fast"] / (phi["fast"] + phi["slow"]), phi["slow"] / (phi["fast"] + phi["slow"])
        ax.plot(V, w_f * _curve(ff, V) + w_s * _curve(fs, V), "k:", lw=1.5,
                label=f"mean of fast and slow fits (area-weighted, {100 * w_s:.1f} % slow)")
    return _finish_velocity_plot(fig, ax, path, "stress P (kPa)", "force-velocity (squares: isometric)", 6.5)


def power_velocity(path, fv, fits, models, ref):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for i, lev in enumerate(models):
        m = ref[lev]
        c = _colour(lev, i)
        sel = fv[(fv.level == lev) & (fv.model == m)]
        ax.plot(sel.velocity_L0_per_s, sel.stress_kPa * sel.velocity_L0_per_s, "o", color=c,
                label=f"{lev} {m}")
        f = fits.get((lev, m))
        if f is None:
            continue
        V = np.linspace(0.0, f.Vmax_L0_per_s, 300)
        ax.plot(V, _curve(f, V) * V, "-", color=c, lw=1)
        Popt = float(f.stress(f.Vopt_L0_per_s)) * f.Vopt_L0_per_s
        ax.plot([f.Vopt_L0_per_s], [Popt], "*", color=c, ms=12,
                label=f"{lev}: Vopt {f.Vopt_L0_per_s:.3f} L0/s, Pmax {Popt:.2f} kPa L0/s")
        ax.axvline(f.Vopt_L0_per_s, color=c, ls=":", lw=0.8)
    return _finish_velocity_plot(fig, ax, path, "power P V (kPa L0/s)",
                                 "power-velocity (stars: optimum of the fitted curve)", 7)


def slack(path, sl, slack_fit_rows):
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
    """Fitted k_c and Vmax of the bundle against the velocity window, per model."""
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


def all_figures(fig_dir: Path, fv, fits, traces, sl, slack_fit_rows, models, ref, P_iso, wstudy=None) -> list[Path]:
    out = []
    steps = [("load_clamp_traces.png", lambda p: load_clamp_traces(p, traces, list(models))),
             ("force_velocity.png", lambda p: force_velocity(p, fv, fits, models, ref, P_iso)),
             ("power_velocity.png", lambda p: power_velocity(p, fv, fits, models, ref))]
    if len(sl):
        steps.append(("slack_test.png", lambda p: slack(p, sl, slack_fit_rows)))
    if wstudy is not None and len(wstudy):
        steps.append(("window_study.png", lambda p: window_study(p, wstudy)))
    for name, fn in steps:
        try:
            out.append(fn(Path(fig_dir) / name))
        except Exception as e:  # noqa: BLE001  (a figure never sinks the run)
            log.warning("figure %s failed: %s", name, e)
    return out
