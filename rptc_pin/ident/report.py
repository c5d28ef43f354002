"""DIR/report.md of ``rptc-pin identify`` and its figures: measured vs predicted effort per joint
(identified model and URDF), the residuals, and the held-out log when there is one."""

from __future__ import annotations

from pathlib import Path

__all__ = ["effort_figure", "write_report"]

#: Longest stretch a figure shows [s]: the first seconds of the log.
SHOWN = 10.0


def effort_figure(states, pred, urdf, names, title: str):
    """One row per joint: measured (filtered), identified and URDF effort [N·m]; returns the figure."""
    import matplotlib.pyplot as plt

    n = len(names)
    keep = states.t - states.t[0] <= SHOWN
    t = states.t[keep]
    fig, axes = plt.subplots(n, 1, figsize=(9, 1.6 * n + 0.8), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(t, states.effort[keep, i], "k-", lw=1.2, label="measured (filtered)")
        ax.plot(t, pred[keep, i], "C0--", lw=1.0, label="identified")
        ax.plot(t, urdf[keep, i], "C3:", lw=1.0, label="URDF")
        ax.set_ylabel(f"{names[i]}\n[N·m]", fontsize=7)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7, ncol=3, loc="upper right")
    axes[0, 0].set_title(title, fontsize=9)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def residual_figure(states, pred, names):
    """The identified model's residual τ_meas − τ_pred per joint [N·m]; returns the figure."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3))
    for i, nm in enumerate(names):
        ax.plot(states.t, states.effort[:, i] - pred[:, i], lw=0.6, label=nm)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("residual [N·m]")
    ax.legend(fontsize=6, ncol=min(len(names), 7))
    fig.tight_layout()
    return fig


def write_report(out: Path, ident, data: dict, *, figures: bool = True) -> Path:
    """report.md (and fig_fit.png, fig_residuals.png, fig_held_out.png with ``figures``)."""
    from ..scenario.outdir import atomic_write

    names = ident.robot.joint_names
    fit = ident.fit
    shown = []
    if figures:
        import matplotlib.pyplot as plt

        pairs = [("fig_fit.png", ident.states, "the fit's data")]
        if ident.validation is not None:
            pairs.append(("fig_held_out.png", ident.validation, "held-out log"))
        for fname, st, what in pairs:
            pred = fit.predict(st.q, st.v, st.a)
            urdf = fit.predict(st.q, st.v, st.a, pi=fit.space.prior)
            fig = effort_figure(st, pred, urdf, names, f"effort on {what}: measured, identified, URDF")
            fig.savefig(out / fname, dpi=110)
            plt.close(fig)
            shown.append((fname, what))
            if fname == "fig_fit.png":
                fig = residual_figure(st, pred, names)
                fig.savefig(out / "fig_residuals.png", dpi=110)
                plt.close(fig)
                shown.append(("fig_residuals.png", "residuals of the fit"))
    f = data["fit"]
    lines = [
        f"# Identification of {ident.robot.name}",
        "",
        f"Logs: {', '.join(f'`{s}`' for s in ident.sources)}; {fit.samples} samples at {1 / ident.states.dt:.4g} Hz "
        f"after a zero-phase Butterworth low-pass at {ident.states.cutoff:g} Hz.",
        "",
        f"- base parameters: {fit.space.r} of {fit.space.p} (the rank of the regressor)",
        f"- condition number of the base regressor (unit columns): {fit.condition:.4g}",
        f"- relative RMS effort error on the fit's data: identified {100 * f['relative_rms']:.3g} %, "
        f"URDF {100 * f['urdf_relative_rms']:.3g} %",
    ]
    if "held_out" in data:
        h = data["held_out"]
        lines.append(
            f"- held out: identified {100 * h['relative_rms']:.3g} %, URDF {100 * h['urdf_relative_rms']:.3g} %"
        )
    lines += [
        f"- uncertainty: {len(fit.models)} physically consistent models; M(q) within ±{ident.uncertainty:.3g} "
        "of the identified model's (the `uncertainty` of identified.toml)",
        "",
        "| joint | residual RMS [N·m] | rel. RMS | URDF rel. RMS | armature [kg·m²] | viscous [N·m·s/rad] "
        "| Coulomb [N·m] |",
        "|---|---|---|---|---|---|---|",
    ]
    n = fit.space.n
    for k, nm in enumerate(names):
        lines.append(
            f"| {nm} | {f['residual_rms'][nm]:.4g} | {100 * f['relative_rms_per_joint'][nm]:.3g} % | "
            f"{100 * f['urdf_relative_rms_per_joint'][nm]:.3g} % | {fit.pi[10 * n + k]:.4g} | "
            f"{fit.pi[11 * n + k]:.4g} | {fit.pi[12 * n + k]:.4g} |"
        )
    masses = fit.pi[: 10 * n].reshape(n, 10)[:, 0]
    urdf_m = fit.space.prior[: 10 * n].reshape(n, 10)[:, 0]
    lines += [
        "",
        "Body masses [kg] (identified / URDF; a mass the data cannot see stays near the URDF's): "
        + ", ".join(f"{a:.3g}/{b:.3g}" for a, b in zip(masses, urdf_m, strict=True)),
        "",
    ]
    for fname, what in shown:
        lines += [f"![{what}]({fname})", ""]
    if ident.notes:
        lines += ["Notes from the log readers:", ""] + [f"- {x}" for x in ident.notes] + [""]
    with atomic_write(out / "report.md") as fh:
        fh.write("\n".join(lines))
    return out / "report.md"
