"""The reproduction report: ``report.md`` and the files of ``sea-pin reproduce``.

:func:`reproduce` runs the studies of :mod:`sea_pin.studies.reproduce` (which return data),
renders their figures (:mod:`sea_pin.views.plotting`), the Fig. 7 animation
(:mod:`sea_pin.views.meshcat`), ``reproduce.json`` and the report table comparing every number
with the paper's (:func:`write_report`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from .._io import atomic_write_text, write_json
from ..errors import SeaPinError, describe
from ..io import save_sweep
from ..studies.reproduce import (
    AMPLITUDES,
    COINCIDENCE_TOL,
    NNM_ORBITS,
    PAPER,
    QUICK_AMPLITUDES,
    QUICK_CROSSING_MARGIN,
    QUICK_NNM_ORBITS,
    XI_EXCITE,
    Echo,
    fmt,
    hardware_study,
    nnm_study,
    simulation_study,
    sweep_study,
)
from . import plotting
from .nnm import law_comparison_figure


# ------------------------------------------------------------------------ report
def _pct(x: Any) -> str:
    return "n/a" if x is None else f"{100 * float(x):.1f} %"


def _pct_fine(x: Any) -> str:
    return "n/a" if x is None else f"{100 * float(x):.2f} %"


def cell(text: Any) -> str:
    """Text for a Markdown table cell, every ``|`` escaped by a backslash (else the row would shift)."""
    return str(text).replace("|", "\\|")


def table_row(cells: Any) -> str:
    """One Markdown table row from its cells (escaped by :func:`cell`)."""
    return "| " + " | ".join(cell(c) for c in cells) + " |"


def report_rows(numbers: dict[str, Any]) -> list[tuple[str, str, str, str]]:
    """(quantity, paper, sea_pin, why they differ) rows of the report's table."""
    sw, f6, f7 = numbers["sweep"], numbers["fig6"], numbers["fig7"]
    ser = f6["amplitude_series"]
    best = sw["argmax"]
    return [
        ("optimal stiffness, simulation model (argmax alpha) [Nm/rad]",
         "figure only (Fig. 4)", fmt((best["k1"], best["k2"]), ".1f"),
         "grid resolution; link-1 length and motor inertia assumed (SPEC §8); see the note "
         "on the argmax below"),
        ("optimal stiffness, hardware setup [Nm/rad]", fmt(PAPER["hardware_optimum"], ".1f"),
         fmt(f7["stiffness"], ".1f"), "taken from the paper (not swept here)"),
        ("alpha at the Fig. 6 operating point", fmt(PAPER["alpha"], ".2f"),
         fmt(f6["alpha"], ".4f"),
         f"the paper's amplitude is not given; ours is {f6['amplitude']} rad, which gives a "
         "much smaller eigenvalue variation (next rows)"),
        ("beta at the Fig. 6 operating point", fmt(PAPER["beta"], ".2f"),
         fmt(f6["beta"], ".4f"), "same operating point as alpha; beta uses K_d = lambda0 "
         "M(q_d(t)) over our window"),
        ("eigenvalue variation at the Fig. 6 operating point", _pct(PAPER["eigenvalue_variation"]),
         _pct(f6["eigenvalue_variation"]), "amplitude target (0.5 rad) and link-1 length "
         "assumed"),
        ("alpha at 58.3 % eigenvalue variation (amplitude series, interpolated)",
         fmt(PAPER["alpha"], ".2f"), fmt(ser["alpha_at_paper_variation"], ".4f"),
         "compares at the paper's nonlinearity instead of at an unknown amplitude"),
        ("eigenvalue variation where alpha crosses 1", "just above 58.3 % (\"limit\")",
         _pct(ser["crossing_variation"]), "link-1 length, stiffness optimum and window "
         "definition assumed"),
        ("Spearman correlation of alpha with beta over the sweep", "reciprocal (negative)",
         fmt(sw["spearman_alpha_beta"], ".4f"), "the paper shows maps only"),
        ("max |q1 - q2|, Fig. 6 run [rad]", "exactly coincident",
         fmt(f6["max_link_difference"], ".3e"),
         f"the desired motions coincide exactly; the PD is sampled and held at "
         f"{f6['rate_hz'] / 1000:g} kHz (assumed), the feed-forward is continuous"
         + _hold_note(f6, "max_link_difference")),
        ("max link tracking error, Fig. 6 [rad]", "no number",
         fmt(f6["max_link_tracking_error"], ".3e"),
         "same run; sampled PD, continuous feed-forward" + _hold_note(f6,
                                                                  "max_link_tracking_error")),
        ("max link tracking error, Fig. 7 [rad]", "\"tracks precisely\" (no number)",
         fmt(f7["max_link_tracking_error"], ".3e"), "1 kHz sampled PD (assumed) with a "
         "continuous feed-forward"),
        ("motor/link amplitude ratio, Fig. 7 (joint 1, joint 2)", "\"different in amplitude\"",
         fmt(f7["amplitude_ratio"], ".4f"), "motor inertia B and link-1 length assumed"),
        ("phase of theta_i relative to q_i, Fig. 7 [deg] (joint 1, joint 2)",
         "\"slightly phase shifted\"", fmt(f7["phase_motor_vs_link_deg"], ".4f"),
         "spring damping d = 0.01 Nms/rad and the Coriolis terms of theta_d"),
        *_nnm_rows(numbers),
    ]


def _nnm_rows(numbers: dict[str, Any]) -> list[tuple[str, str, str, str]]:
    """The table row of the NNM law where the linear method's alpha has fallen to 1 (if run)."""
    cross = ((numbers.get("nnm") or {}).get("paper-sim") or {}).get("crossing")
    if cross is None:
        return []
    return [("alpha where the linear method's alpha falls to 1, motion on the NNM instead (SPEC §10)",
             "alpha < 1 beyond the limit (§5.2)",
             f"{fmt(cross['nnm']['alpha'], '.4f')} at {cross['amplitude']:.3f} rad "
             f"(linear: {fmt(cross['paper']['alpha'], '.4f')})",
             "the paper could not follow the robot's nonlinear mode; see 'Beyond the paper'")]


def _hold_note(f6: dict[str, Any], key: str) -> str:
    """'; with a held feed-forward: x (average) / y (sample)' for a Fig. 6 quantity."""
    holds = f6.get("holds") or {}
    if not holds:
        return ""
    return "; with a held feed-forward: " + " / ".join(
        f"{fmt(v[key], '.2e')} ({name})" for name, v in holds.items())


def write_report(out: Path, numbers: dict[str, Any], runtime_s: float | None = None) -> Path:
    """Write ``report.md`` from the numbers of :func:`reproduce`."""
    sw, f6, f7 = numbers["sweep"], numbers["fig6"], numbers["fig7"]
    ser = f6["amplitude_series"]
    growth = math.exp(2.0 * math.pi * abs(XI_EXCITE))
    excess6 = f6["sustain_amplitude"] / f6["amplitude"] - 1.0
    excess7 = f7["sustain_amplitude"] / f7["amplitude"] - 1.0
    gap = _gap(ser["runs"], PAPER["eigenvalue_variation"])
    exceeded = ", ".join(f"{k} max {fmt(v['max'], '.3g')} > {fmt(v['limit'], 'g')}"
                         for k, v in f7["limits"].items())
    lines = [
        "# sea_pin reproduction of Petit et al., SYROCO 2012",
        "",
        "Generated by `sea-pin reproduce`" + (" --quick" if numbers["quick"] else "")
        + f" with a {sw['grid']} x {sw['grid']} stiffness grid.",
    ]
    if runtime_s is not None:
        lines += ["", f"Runtime: {runtime_s:.0f} s wall clock (varies from run to run)."]
    lines += [
        "",
        "## Paper vs sea_pin",
        "",
        "| quantity | paper | sea_pin | why they differ |",
        "|---|---|---|---|",
    ]
    lines += [table_row(r) for r in report_rows(numbers)]
    lines += [
        "",
        "## Fig. 4-5: stiffness sweep (paper-sim)",
        "",
        f"k1, k2 in {fmt(sw['k1'], '.0f')} Nm/rad; excite xi = -0.42/sqrt(2) until the desired "
        "amplitude reaches 0.5 rad, 4 sustain periods, stop xi = 0.3, seed direction (1, 1); "
        f"run length {sw['duration']} s. Points: {sw['status_counts']}.",
        "",
        f"* argmax of alpha: k = ({best_k(sw)}) Nm/rad, alpha = {sw['argmax']['alpha']:.4f}, "
        f"beta = {sw['argmax']['beta']:.4f}.",
        f"* alpha spans {fmt(sw['alpha_range'], '.3f')}, beta spans "
        f"{fmt(sw['beta_range'], '.3f')}.",
        f"* Spearman correlation of alpha with beta: {fmt(sw['spearman_alpha_beta'], '.4f')} "
        "(negative: alpha and beta behave reciprocally, as the paper states).",
        f"* {sw['edge_note']}",
        "* Every point is compared at the same amplitude: the trigger compares the target with "
        "the amplitude the oscillation will have after the quarter-period ramp to xi = 0 "
        "(exact for the linear equal-xi generator), so the sustain phase runs at 0.5 rad plus "
        "the small excess of checking the trigger once per 1 kHz sample (at xi = -0.42/sqrt(2) "
        f"the amplitude grows {growth:.2f}x per period). At the argmax it is "
        f"{f6['sustain_amplitude']:.4f} rad ({100 * excess6:+.2f} %; over the amplitude series "
        f"the excess is at most {_pct_fine(ser['max_sustain_excess'])}). The run maximum of the "
        f"desired envelope, {fmt(sw['max_amplitude_range'], '.3f')} rad over the grid, is "
        "taken during the ramp, where the envelope at the instantaneous xi is not an amplitude "
        "of the motion.",
        f"* The motor-loop margin sqrt(K_P/B)/sqrt(lambda_max) (SPEC §5) falls to "
        f"{sw['min_motor_loop_margin']:.3g} on the grid: with the assumed B = 0.1 kg m^2 the "
        "motor loop is not faster than the second intrinsic mode at the stiff end.",
        "",
        "![alpha and beta](fig4_5_sweep.png)",
        "",
        "## Fig. 6: simulation model at the argmax",
        "",
        f"k = {fmt(f6['stiffness'], '.1f')} Nm/rad, lambda0 = {f6['lambda0']:.4g} 1/s^2 "
        f"(f0 = {f6['f0_hz']:.4g} Hz), amplitude target {f6['amplitude']} rad, "
        f"xi = -0.42/sqrt(2) while exciting.",
        "",
        f"* alpha = {f6['alpha']:.4f}, beta = {fmt(f6['beta'], '.4f')}, eigenvalue variation "
        f"{_pct(f6['eigenvalue_variation'])}, status {f6['status']}"
        + (f" (exceeded: {', '.join(f6['limits_exceeded'])})" if f6["limits_exceeded"] else "")
        + ".",
        f"* max |dq| / max |dtheta| = {f6['max_velocity_ratio']:.4f} (paper: link velocities "
        "slightly larger than motor velocities).",
        f"* Links: the desired motions differ by {f6['max_desired_link_difference']:.1e} rad "
        f"(e = (1, 1)); the simulated ones by {f6['max_link_difference']:.3e} rad "
        f"(tolerance {COINCIDENCE_TOL:g} rad: {'met' if f6['links_coincide'] else 'NOT met'}). "
        f"The PD is sampled and held at {f6['rate_hz'] / 1000:g} kHz; the feed-forward "
        f"B ddtheta_d + tau_v is applied as a continuous signal ({f6['feedforward']!r}). Max "
        f"|q - q_d| = {f6['max_link_tracking_error']:.3e} rad, max |theta - theta_d| = "
        f"{f6['max_motor_tracking_error']:.3e} rad.",
        *([("* Side note, held feed-forward at the same rate: "
            + "; ".join(f"{name!r}: max |q1 - q2| = {v['max_link_difference']:.2e} rad, max "
                        f"|q - q_d| = {v['max_link_tracking_error']:.2e} rad, alpha = "
                        f"{v['alpha']:.4f}" for name, v in f6["holds"].items())
            + ". Holding the feed-forward over a sample makes the links differ by far more "
            "than the tolerance; alpha hardly changes.")] if f6.get("holds") else []),
        f"* Sustain amplitude {f6['sustain_amplitude']:.4f} rad for a target of "
        f"{f6['amplitude']} rad ({100 * excess6:+.2f} %; the envelope grows "
        f"{100 * (f6['step_growth'] - 1):.2f} % per sample while exciting). Motor-loop margin "
        f"{f6['motor_loop_margin']:.3g}"
        + (" (< 1: the singular-perturbation assumption of §4.2 does not hold with the "
           "assumed B; the PD still tracks theta_d to the error above)"
           if f6["motor_loop_margin"] < 1 else "") + ".",
        "",
        "![Fig. 6 analogue](fig6_simulation.png)",
        "",
        "### Amplitude series",
        "",
        "| target amplitude [rad] | sustain amplitude [rad] | alpha | beta | eigenvalue "
        "variation | status | limits exceeded |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in ser["runs"]:
        lines.append(table_row((
            f"{r['amplitude']:g}", fmt(r.get("sustain_amplitude"), ".4f"), fmt(r["alpha"], ".4f"),
            fmt(r["beta"], ".4f"), _pct(r["eigenvalue_variation"]), r["status"],
            ", ".join(r["limits_exceeded"]) or r["reason"] or "-")))
    lines += [
        "",
        f"* alpha crosses 1 at an eigenvalue variation of {_pct(ser['crossing_variation'])} "
        f"(target amplitude {fmt(ser['crossing_amplitude'], '.3f')} rad); the paper calls 58.3 % the "
        "practical limit beyond which alpha < 1.",
        f"* At 58.3 % variation (target amplitude "
        f"{fmt(ser['amplitude_at_paper_variation'], '.3f')} rad) alpha = "
        f"{fmt(ser['alpha_at_paper_variation'], '.4f')} (paper: 1.50)"
        + (f"; interpolated across the gap {_pct(gap[0])} ... {_pct(gap[1])} of the series"
           if gap else "") + ".",
        "* The sustain amplitude equals the target: the largest excess over the series is "
        f"{_pct_fine(ser['max_sustain_excess'])} (the trigger is checked once per sample), so "
        "the eigenvalue variation and alpha are smooth functions of the target.",
        f"* First amplitude with an exceeded limit: {fmt(ser['first_limit_amplitude'], 'g')} rad "
        f"(paper-sim limits are generous assumptions: deflection "
        f"{fmt(max(f6['deflection_limit']), 'g')} rad, motor torque "
        f"{fmt(max(f6['torque_limit']), 'g')} Nm; the simulation keeps running and reports "
        "them).",
        "",
        "![alpha vs eigenvalue variation](fig6_amplitude_series.png)",
        "",
        "## Fig. 7: hardware setup",
        "",
        f"k = {fmt(f7['stiffness'], '.1f')} Nm/rad, K_P = diag{fmt(f7['kp'], '.0f')}, "
        f"K_D = diag{fmt(f7['kd'], '.4g')} (critically damped), B = "
        f"{fmt(f7['motor_inertia'], 'g')} kg m^2, lambda0 = {f7['lambda0']:.4g} 1/s^2 "
        f"(f0 = {f7['f0_hz']:.4g} Hz), amplitude target {f7['amplitude']} rad.",
        "",
        f"* max |q - q_d| = {f7['max_link_tracking_error']:.3e} rad, max |theta - theta_d| = "
        f"{f7['max_motor_tracking_error']:.3e} rad, max |q1 - q2| = "
        f"{f7['max_link_difference']:.3e} rad.",
        f"* Over the sustain window {fmt(f7['window'], '.4f')} s (sine fit at f0): link "
        f"amplitudes {fmt(f7['link_amplitude'], '.4f')} rad, motor amplitudes "
        f"{fmt(f7['motor_amplitude'], '.4f')} rad, ratio {fmt(f7['amplitude_ratio'], '.4f')}; "
        f"phase of theta_i relative to q_i {fmt(f7['phase_motor_vs_link_deg'], '.4f')} deg "
        f"(desired: ratio {fmt(f7['desired_amplitude_ratio'], '.4f')}, phase "
        f"{fmt(f7['desired_phase_motor_vs_link_deg'], '.4f')} deg).",
        f"* Sustain amplitude {f7['sustain_amplitude']:.4f} rad for a target of "
        f"{f7['amplitude']} rad ({100 * excess7:+.2f} %): at f0 = {f7['f0_hz']:.3g} Hz the "
        f"envelope grows {100 * (f7['step_growth'] - 1):.2f} % per 1 kHz sample while exciting, "
        "the trigger is checked once per sample, and the predicted post-ramp amplitude it "
        "checks is a linear function of the state that grows unevenly within a period, so the "
        "excess can exceed one sample's envelope growth.",
        "* Why the motors differ from the links: theta_d = q_d + K^-1 tau_d with tau_d = "
        "-lambda0 M(q_d) (q_d - q*) + c in the sustain phase, so theta_i / q_i = 1 - lambda0 "
        "(M e)_i / (k_i (1 + j omega0 d_i / k_i)). Joint 1's spring nearly embodies the mode "
        "(lambda0 (M e)_1 / k_1 close to 1), so its motor moves little and the small residual "
        "takes its phase from the spring damping term j omega0 d_1 / k_1; joint 2's motor moves "
        "about half as far as its link, slightly ahead of it.",
        f"* alpha = {f7['alpha']:.4f}, beta = {fmt(f7['beta'], '.4f')}, status {f7['status']}"
        + (f" (exceeded: {exceeded})" if exceeded else "") + ".",
        f"* Animation: {f7['animation'] or 'not written'}"
        + (f" ({f7['animation_error']})" if f7.get("animation_error") else "") + ".",
        "",
        "![Fig. 7 analogue](fig7_hardware.png)",
        "",
        *nnm_section(numbers.get("nnm")),
        "## Why our numbers differ from the paper's (SPEC §8 assumptions)",
        "",
        "* **Link-1 length** (2 CoM_1 = 0.332 m / 0.084 m, assumed): it sets the coupling term "
        "m2 l1 c2 cos q2 of M(q), hence how fast lambda_1(q) varies with the amplitude and where "
        "alpha crosses 1, and the off-diagonal of K_d that diagonal springs cannot embody.",
        "* **Motor inertia B** (0.1 / 0.005 kg m^2, assumed): theta_d = q_d + K^-1 tau_d does "
        "not depend on B, so alpha and beta hardly do; B sets the motor-loop margin "
        f"(Fig. 6: {f6['motor_loop_margin']:.3g}, Fig. 7: {f7['motor_loop_margin']:.3g}) and with "
        "it the tracking errors and the motor torque.",
        "* **Control rate** (1 kHz, assumed): the PD is sampled and held at this rate and the "
        "feed-forward is interpolated from samples at this rate; the simulated links coincide "
        f"to {f6['max_link_difference']:.1e} rad (Fig. 6) and {f7['max_link_difference']:.1e} "
        "rad (Fig. 7), not exactly.",
        "* **Amplitude target** (0.5 rad sim, 0.15 rad hardware, assumed): the paper gives no "
        "amplitude for Fig. 6 and 7. alpha falls with amplitude, so we also compare at the "
        "paper's eigenvalue variation via the amplitude series.",
        "* **Window definition**: the paper integrates over 'an oscillation period' at an "
        "arbitrary t1; we use the whole periods of the sustain phase after its quarter-period "
        "xi ramp, where the desired motion is a pure oscillation.",
        "* **Feed-forward** (assumed): B theta_dd + tau_v is known in advance from the "
        "generator, so we apply it as a continuous signal (quadratic interpolation of the "
        "samples at the integrator's stage times) while the PD stays sampled. Holding it per "
        "sample instead ('average': trapezoid mean; 'sample': plain zero-order hold) raises the "
        "tracking errors and the link difference by orders of magnitude (Fig. 6 side note), "
        "not alpha or beta.",
        "* The paper's hardware optimum k1 = 7.0 Nm/rad lies outside Table 1's stated range "
        "(2.4 ... 6.5); we use it as published.",
    ]
    problems = numbers.get("problems") or []
    if problems:
        lines += ["", "## Problems", ""] + [f"* {p}" for p in problems]
    text = "\n".join(lines) + "\n"
    return atomic_write_text(out / "report.md", text)


def _both(row: dict[str, Any], key: str, spec: str) -> str:
    """'linear / NNM' of one number of a comparison row."""
    return f"{fmt(row['paper'][key], spec)} / {fmt(row['nnm'][key], spec)}"


def _nnm_table(st: dict[str, Any]) -> list[str]:
    """The comparison tables of one robot, both laws at each amplitude: embodiment, then energy."""
    rows = [(r, "") for r in st["runs"]]
    if st["crossing"] is not None:
        rows.append((st["crossing"], " (linear alpha = 1)"))
    rows.sort(key=lambda x: x[0]["amplitude"])
    lines = [
        "| amplitude [rad] | T / T_lin | alpha linear / NNM | beta linear / NNM | eigenvalue variation "
        "linear / NNM | max spring deflection linear / NNM [rad] | max link tracking error linear / NNM "
        "[rad] | limits exceeded linear / NNM |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r, note in rows:
        p, q = r["paper"], r["nnm"]
        lines.append(table_row((
            f"{r['amplitude']:.3f}{note}", f"{r['period_ratio']:.4f}", _both(r, "alpha", ".3f"),
            _both(r, "beta", ".3f"), f"{_pct(p['eigenvalue_variation'])} / {_pct(q['eigenvalue_variation'])}",
            _both(r, "max_deflection", ".3f"), _both(r, "max_link_tracking_error", ".1e"),
            f"{', '.join(p['limits_exceeded']) or '-'} / {', '.join(q['limits_exceeded']) or '-'}")))
    lines += [
        "",
        "Motor energy per period of the sustained motion, linear / NNM [J], and the peak motor torque in "
        "the window [Nm]; the rigid robot is driven along the same link motion (SPEC §10):",
        "",
        "| amplitude [rad] | positive work | net work | copper loss | rigid robot: positive work | rigid "
        "robot: copper loss | peak motor torque | rigid robot: peak torque |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r, note in rows:
        lines.append(table_row((
            f"{r['amplitude']:.3f}{note}", *(_both(r, key, ".4g") for key in (
                "positive_work_per_cycle", "net_work_per_cycle", "copper_loss_per_cycle",
                "rigid_positive_work_per_cycle", "rigid_copper_loss_per_cycle", "peak_torque",
                "rigid_peak_torque")))))
    return lines


def _family_line(st: dict[str, Any]) -> str:
    fam, runs = st["family"], sorted(st["runs"], key=lambda r: r["amplitude"])
    unstable = [E for E, ok in zip(fam["energy"], fam["stable"], strict=True) if not ok]
    branches = ", ".join(f"{lo:.4g} and {hi:.4g} J" for lo, hi in fam["branch_points"])
    end = ("" if fam["stop_reason"] == "energy reached"
           else f" The continuation stopped there: {fam['stop_message']}.")
    return (f"* The family, continued to {fam['energy'][-1]:.4g} J (amplitude "
            f"{fam['amplitude'][-1]:.3f} rad): T / T_lin from {runs[0]['period_ratio']:.4f} to "
            f"{runs[-1]['period_ratio']:.4f}; "
            + (f"unstable (Floquet multipliers off the unit circle) from {min(unstable):.4g} J; "
               if unstable else "every orbit stable; ")
            + (f"branch points between {branches}." if branches else "no branch point.") + end)


def _alpha_lines(st: dict[str, Any]) -> list[str]:
    runs = sorted(st["runs"], key=lambda r: r["amplitude"])
    estimate = ", ".join("inf" if a is None else f"{a:.3g}" for a in runs[0]["alpha_estimate"])
    out = [
        "* With D > 0 the motors move on the NNM only to put back what the spring damping takes. Along an "
        "orbit the motor filter (eq. 17) reads D (dtheta_d - dq_d) + K (theta_d - q_d) = K (theta* - q_d), "
        "so theta_d - theta* ~ (D/K) dq_d for D omega / K << 1: alpha ~ K_i / (D_i omega) for a sinusoidal "
        f"orbit (here ({estimate}) per joint at {runs[0]['amplitude']:.3f} rad), and a harmonic k of the "
        "orbit enters the motor motion k times more than the link motion."]
    lower = [f"{r['amplitude']:.3f}" for r in runs if r["nnm"]["alpha"] is not None
             and r["paper"]["alpha"] is not None and r["nnm"]["alpha"] < r["paper"]["alpha"]]
    if not lower:
        out.append("* The NNM law's alpha is above the linear law's at every amplitude compared.")
        return out
    res = [r for r in runs if r["resonant_harmonic"] is not None]
    note = ""
    if res:
        big = max(res, key=lambda r: r["resonant_harmonic"]["amplitude"])
        h = big["resonant_harmonic"]
        note = (f" The orbits run into an internal resonance: the second linear mode is "
                f"{fmt(st['mode_frequency_ratio'], '.3f')} times faster than the first, and harmonic "
                f"{h['k']} of the orbit at {big['amplitude']:.3f} rad is {h['amplitude']:.3g} rad on joint "
                f"{h['joint'] + 1}.")
    out.append(f"* The NNM law's alpha is below the linear law's at {', '.join(lower)} rad.{note}")
    return out


def _energy_lines(st: dict[str, Any]) -> list[str]:
    runs = sorted(st["runs"], key=lambda r: r["amplitude"])
    work = [r["nnm"]["positive_work_per_cycle"] / r["paper"]["positive_work_per_cycle"] for r in runs
            if r["nnm"]["positive_work_per_cycle"] and r["paper"]["positive_work_per_cycle"]]
    last = runs[-1]
    out = []
    if work:
        span = (fmt(work[0], ".3f") if len(work) == 1
                else f"from {fmt(min(work), '.3f')} to {fmt(max(work), '.3f')}")
        out.append(f"* Positive motor work per cycle, NNM / linear: {span} over the amplitudes compared.")
    out.append(
        "* Spring deflection: on the NNM the springs carry the motion (the motors stand nearly still when D "
        f"is small): max |theta - q| = {fmt(last['nnm']['max_deflection'], '.3f')} rad at "
        f"{last['amplitude']:.3f} rad (linear law: {fmt(last['paper']['max_deflection'], '.3f')} rad; "
        f"deflection limit {fmt(min(st['deflection_limit']), 'g')} rad); the peak motor torque holds that "
        "spring load.")
    return out


def _crossing_line(cross: dict[str, Any]) -> str:
    p, q = cross["paper"], cross["nnm"]
    return (
        f"* Where the linear method falls below alpha = 1 (amplitude {cross['amplitude']:.3f} rad, linear "
        f"alpha {fmt(p['alpha'], '.4f')}, eigenvalue variation {_pct(p['eigenvalue_variation'])}), the "
        f"NNM law gives alpha = {fmt(q['alpha'], '.4f')} and beta = {fmt(q['beta'], '.4f')} (eigenvalue "
        f"variation {_pct(q['eigenvalue_variation'])}), {fmt(q['positive_work_per_cycle'], '.4g')} J of "
        f"positive motor work per cycle (linear: {fmt(p['positive_work_per_cycle'], '.4g')} J; the rigid "
        f"robot on the NNM motion: {fmt(q['rigid_positive_work_per_cycle'], '.4g')} J) and a peak motor "
        f"torque of {fmt(q['peak_torque'], '.4g')} Nm (linear: {fmt(p['peak_torque'], '.4g')} Nm). The "
        f"orbit is {'stable' if cross['stable'] else 'unstable'}; the links follow it to "
        f"{fmt(q['max_link_tracking_error'], '.2e')} rad.")


def nnm_section(nnm: dict[str, Any] | None) -> list[str]:
    """The report's section comparing the linear generator with the NNM law (empty without data)."""
    if not nnm:
        return []
    lines = [
        "## Beyond the paper: motion on the nonlinear normal mode (SPEC §10)",
        "",
        "The paper's generator makes the links a linear one-mode oscillator (K_d = lambda0 M(q_d)), which "
        "the springs embody only while M(q) stays near M(q*). The NNM law (`sea-pin simulate --law nnm`, "
        "`sea_pin.laws.nnm.NnmLaw`) takes the desired link motion from the robot's own nonlinear normal "
        "mode instead: the family of periodic (brake) orbits of the links with the motors held at theta*, "
        "found by shooting and pseudo-arclength continuation. From rest the energy is raised along the "
        "family in 5 periods, held for 4 periods of the target orbit and lowered; the same motor filter and "
        "PD track the motion. Both laws run at the same amplitude (the largest joint excursion of the "
        "sustained motion: the linear law's amplitude target is set to the NNM orbit's) and are evaluated "
        "over whole periods of their sustain phase. Motor work is per period of the sustained motion (the "
        "NNM orbit's own period, T / T_lin below), for the SEA robot and for the rigid robot driven along "
        "the same link motion (SPEC §10).",
        "",
    ]
    for name, st in nnm.items():
        title = f"### {name}, k = {fmt(st['stiffness'], 'g')} Nm/rad, d = {fmt(st['damping'], 'g')} Nms/rad"
        lines += [title, ""]
        if not st["runs"]:
            lines += [f"* No orbit to compare: the family ends at {st['family']['amplitude'][-1]:.4g} rad, "
                      f"below the first compared amplitude ({st['family']['stop_message']}).", ""]
            continue
        lines += [*_nnm_table(st), ""]
        if st.get("crossing") is not None:
            lines.append(_crossing_line(st["crossing"]))
        elif st.get("crossing_note"):
            lines.append(f"* No NNM run where the linear method's alpha falls to 1: {st['crossing_note']}.")
        lines += [_family_line(st), *_alpha_lines(st), *_energy_lines(st), ""]
    if any(st["runs"] for st in nnm.values()):
        lines += ["![linear generator vs NNM law](nnm_comparison.png)", ""]
    return lines


def _gap(runs: list[dict[str, Any]], x0: float) -> tuple[float, float] | None:
    """The variations of the two runs bracketing x0 if they are more than 20 points apart."""
    var = sorted(r["eigenvalue_variation"] for r in runs if r["eigenvalue_variation"] is not None)
    for a, b in zip(var, var[1:], strict=False):
        if a <= x0 <= b and b - a > 0.2:
            return a, b
    return None


def best_k(sw: dict[str, Any]) -> str:
    """'k1, k2' of the sweep argmax, formatted."""
    return f"{sw['argmax']['k1']:.1f}, {sw['argmax']['k2']:.1f}"


# -------------------------------------------------------------------- driver
def reproduce(out_dir: str | Path, *, grid: int = 8, quick: bool = False,
              echo: Echo | None = None) -> dict[str, Any]:
    """Run the three studies, write figures, ``reproduce.json`` and ``report.md``.

    Args:
        out_dir: Output folder (created).
        grid: Points per stiffness axis of the sweep.
        quick: Shorter amplitude series (for tests and smoke runs).
        echo: Progress printer (e.g. ``print``); ``None`` is silent.

    Returns:
        The numbers written to ``reproduce.json`` (``problems`` lists failures of optional
        parts such as the animation).
    """
    start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = echo or (lambda _msg: None)
    problems: list[str] = []

    def lap(study: str, t0: float) -> float:
        now = time.perf_counter()
        say(f"  ({study}: {now - t0:.1f} s)")
        return now

    t0 = start
    say(f"Fig. 4-5: {grid} x {grid} stiffness sweep on paper-sim")
    sweep, sw = sweep_study(grid)
    save_sweep(sweep, out / "sweep")
    plotting.save_sweep_maps(sweep, out / "sweep")
    plotting.save_figure(plotting.sweep_maps(sweep), out / "fig4_5_sweep.png")
    say(f"  argmax k = ({best_k(sw)}), alpha = {sw['argmax']['alpha']:.3f}, "
        f"Spearman = {sw['spearman_alpha_beta']:.3f}")

    t0 = lap("sweep", t0)
    say("Fig. 6: paper-sim at the argmax and the amplitude series")
    k_best = (sw["argmax"]["k1"], sw["argmax"]["k2"])
    res6, f6 = simulation_study(k_best, amplitudes=QUICK_AMPLITUDES if quick else AMPLITUDES,
                                echo=say)
    plotting.save_figure(plotting.simulation_panels(res6), out / "fig6_simulation.png")
    ser = f6["amplitude_series"]
    rows = [r for r in ser["runs"] if r["alpha"] is not None]
    plotting.save_figure(plotting.alpha_vs_variation(
        [r["eigenvalue_variation"] for r in rows], [r["alpha"] for r in rows],
        amplitudes=[r["sustain_amplitude"] for r in rows], crossing=ser["crossing_variation"]),
        out / "fig6_amplitude_series.png")
    if ser["crossing_variation"] is None:
        problems.append("the amplitude series does not cross alpha = 1; extend AMPLITUDES")
    if not f6["links_coincide"]:
        problems.append(f"Fig. 6 links differ by {f6['max_link_difference']:.3g} rad "
                        f"(tolerance {COINCIDENCE_TOL:g} rad)")
    say(f"  alpha = {f6['alpha']:.3f}, crossing at {_pct(ser['crossing_variation'])}")

    t0 = lap("Fig. 6", t0)
    say("Fig. 7: paper-hw excite -> sustain -> stop")
    res7, robot7, f7 = hardware_study(echo=say)
    plotting.save_figure(plotting.hardware_panels(res7), out / "fig7_hardware.png")
    f7["animation"] = None
    f7["animation_error"] = None
    try:
        from .meshcat import export_result_html  # meshcat is imported only when the page is made

        page = export_result_html(res7, robot7, out / "fig7_animation.html", fps=30)
        f7["animation"] = Path(page).name
    except Exception as exc:  # any failure of the viewer is reported, not fatal to the studies
        f7["animation_error"] = describe(exc)
        problems.append(f"Fig. 7 animation failed: {f7['animation_error']}")

    t0 = lap("Fig. 7", t0)
    say("Beyond the paper: the linear generator against motion on the NNM (paper-sim, paper-hw)")
    orbits = QUICK_NNM_ORBITS if quick else NNM_ORBITS
    nnm: dict[str, Any] = {}
    try:
        cross = ser["crossing_amplitude"]
        top = QUICK_CROSSING_MARGIN * cross if quick and cross is not None else None
        nnm["paper-sim"] = nnm_study("paper-sim", k_best, orbits=orbits, max_amplitude=top,
                                     crossing_amplitude=cross, echo=say)
        nnm["paper-hw"] = nnm_study("paper-hw", orbits=orbits, echo=say)
        compared = {name: st for name, st in nnm.items() if st["runs"]}
        if compared:
            plotting.save_figure(law_comparison_figure(compared), out / "nnm_comparison.png")
    except SeaPinError as exc:
        problems.append(f"NNM comparison failed: {describe(exc)}")
    lap("NNM", t0)
    numbers = {"quick": bool(quick), "paper": {k: list(v) if isinstance(v, tuple) else v
                                              for k, v in PAPER.items()},
               "sweep": sw, "fig6": f6, "fig7": f7, "nnm": nnm, "problems": problems}
    write_json(out / "reproduce.json", numbers)
    runtime = time.perf_counter() - start
    write_report(out, numbers, runtime)
    say(f"wrote {out / 'report.md'} and {out / 'reproduce.json'} in {runtime:.0f} s")
    for p in problems:
        say(f"problem: {p}")
    return numbers


