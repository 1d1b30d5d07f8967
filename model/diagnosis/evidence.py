"""The evidence of a diagnosis in sentences a maintenance engineer can read: what the record shows, which
cause explains it, what else could, and how sure the verdict is."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .analysis import Analysis
from .causes import NOISE_READ_FACTOR, CausePosterior, Observation
from .templates import TemplateBank

CAUSE_WORDS = {
    "healthy": "a healthy gearbox",
    "load_sharing": "unequal load sharing between the planets",
    "torque_ripple": "a once-per-revolution (1P) rotor torque ripple",
    "looseness_1": "one loose planet bearing",
    "looseness_2": "two loose planet bearings",
    "looseness_all": "every planet bearing loose",
    "unexplained": "none of the modelled causes",
}


def _lines_sentence(analysis: Analysis, obs: Observation) -> str:
    f_c = analysis.operating_point["carrier_hz"]
    floor = NOISE_READ_FACTOR * obs.fault_sigma
    above = obs.fault > 3 * floor
    if not np.any(above):
        return (
            f"No carrier-harmonic line k f_c (f_c = {f_c:.3f} Hz, k not a multiple of N) stands out of the "
            f"noise: the planets pass the sensor alike."
        )
    strongest = int(obs.orders[int(np.argmax(obs.fault))])
    standing = ", ".join(f"{k} f_c" for k, a in zip(obs.orders, above, strict=True) if a)
    return (
        f"Carrier-harmonic lines stand out at {standing}; "
        f"the strongest, at {strongest} f_c, is {obs.fault.max() / obs.path[0]:.3g}× the planet-pass line N f_c: "
        f"the planets do not pass the sensor alike."
    )


def _band_sentence(obs: Observation, post: CausePosterior, bank: TemplateBank) -> str | None:
    if "support_mode" not in obs.band_names:
        return None
    j = obs.band_names.index("support_mode")
    healthy = bank.member("healthy")[0]["by_eta"][bank.nominal_eta].get("path_bands", {}).get("support_mode")
    if not healthy:
        return None
    ratio = math.exp(obs.bands[j]) / healthy
    meaning = (
        "as in a healthy gearbox"
        if abs(math.log(ratio)) < 0.15
        else "changed: a loose fit softens a planet's support and moves its mode, which no load asymmetry does"
    )
    return (
        f"The transfer-path band of the planets' support mode (3.5–4.9 f_m) carries {ratio:.2f}× the energy "
        f"of its healthy template against its neighbours: {meaning}."
    )


def evidence_sentences(
    analysis: Analysis,
    obs: Observation,
    post: CausePosterior,
    severity: Any,
    bank: TemplateBank,
    lost_contact_from: float | None,
) -> list[str]:
    ev: list[str] = []
    op = analysis.operating_point
    q = severity.quality or {}
    if q.get("level") == "bad":
        ev.append(
            "No verdict: the record's quality is bad ("
            + "; ".join(r["message"] for r in q["reasons"] if r["level"] == "bad")
            + "). To fix: "
            + "; ".join(r["fix"] for r in q["reasons"] if r["level"] == "bad")
            + "."
        )
    elif q.get("level") == "uncertain":
        ev.append(
            "The record's quality is uncertain: "
            + "; ".join(r["message"] for r in q["reasons"] if r["level"] == "uncertain")
            + "."
        )
    if op.get("speed_source") == "refined" and not op.get("speed_contradicted"):
        ev.append(
            f"Carrier speed refined from the record's own lines: {op['speed_rpm']:.4f} ± "
            f"{op['speed_uncertainty_rpm']:.2g} rpm (told {op['speed_told_rpm']:.4g} ± "
            f"{op['speed_told_uncertainty_rpm']:.2g} rpm)."
        )
    if op.get("speed_source") == "estimated":
        ev.append(
            f"Carrier speed estimated from the record's line structure: {op['speed_rpm']:.3f} ± "
            f"{op['speed_uncertainty_rpm']:.3f} rpm (no speed came with it)."
        )
    if not severity.power.get("given", True):
        grid = post.power_kw
        ev.append(
            f"No power came with the record: the templates span {grid.min():.0f}–{grid.max():.0f} kW and the "
            f"verdict is averaged over them; the record favours about {severity.power['estimate_kw']:.0f} kW."
        )
    ev.append(_lines_sentence(analysis, obs))
    band = _band_sentence(obs, post, bank)
    if band:
        ev.append(band)
    ranked = sorted(((name, fam.probability) for name, fam in post.families.items()), key=lambda x: -x[1])
    best, p_best = ranked[0]
    text = f"Most probable cause: {CAUSE_WORDS[best]} (probability {p_best:.2f})"
    rivals = [(n, p) for n, p in ranked[1:] if p >= 0.1]
    if rivals:
        text += "; this record cannot rule out " + ", ".join(f"{CAUSE_WORDS[n]} ({p:.2f})" for n, p in rivals)
    ev.append(text + ".")
    for cause in severity.causes:
        if cause["cause"] == "load_sharing" and cause["probability"] >= 0.1 and cause["parameter"]:
            parameter = cause["parameter"]
            lo, hi = parameter["k_gamma_interval"]
            text = (
                f"Read as unequal load sharing, the lines mean a load-sharing factor K_γ of {lo:.2f}–{hi:.2f} "
                f"(one planet light to one planet heavy)"
            )
            ratio = parameter.get("torque_ratio")
            if ratio is not None and abs(ratio - 1.0) > 0.05:
                # Eq. 117: the same errors share a light torque worse, so say what they mean at rated torque
                r_lo, r_hi = parameter["k_gamma_at_rated_torque_interval"]
                told = severity.power.get("given", True)
                where = f"{100 * ratio:.0f} % of rated torque" if told else f"about {100 * ratio:.0f} % of rated torque"
                text += f" at {where}; the same errors make {r_lo:.2f}–{r_hi:.2f} at rated torque"
                sigma = op.get("power_uncertainty_kw")
                if told and sigma and op.get("power_kw"):
                    # Eq. 118: the rated-torque reading carries the told power's uncertainty
                    text += f" (the power told {op['power_kw']:.0f} ± {sigma:.0f} kW)"
            ev.append(text + ".")
        if cause["cause"] == "torque_ripple" and cause["probability"] >= 0.1 and cause["parameter"]:
            ev.append(
                f"Read as rotor torque ripple, the lines mean a 1P ripple of "
                f"{cause['parameter']['ripple_1p_percent']:.1f} % of the mean torque."
            )
    fit = post.goodness
    if fit.get("dof"):
        verdict = (
            "a good fit" if fit["p_value"] > 0.01 else "a poor fit: the record holds something the templates do not"
        )
        ev.append(
            f"The best template ({CAUSE_WORDS.get(fit['family'], fit['family'])}) leaves χ² = {fit['chi2']:.1f} "
            f"over {fit['dof']} reads (p = {fit['p_value']:.2g}): {verdict}."
        )
    if severity.beyond_loss_of_contact and lost_contact_from is not None:
        ev.append(
            f"From about {lost_contact_from:.0f} % the templates stop changing (the loose ring has lost contact "
            f"with the planet bore): the degree is beyond loss of contact, anywhere from {lost_contact_from:.0f} "
            f"to 100 %."
        )
    loose = severity.looseness or {}
    lo, hi = severity.interval_percent
    if loose.get("degree_percent") is not None:
        l_lo, l_hi = loose["interval_percent"]
        ev.append(
            f"Were it looseness: degree {loose['degree_percent']:.1f} % (90 % interval {l_lo:.1f}–{l_hi:.1f} %), "
            f"and looseness has probability {loose['probability']:.2f}. Over every modelled cause the degree's "
            f"median is {severity.degree_percent:.1f} % (interval {lo:.1f}–{hi:.1f} %), from this record alone."
        )
    else:
        ev.append(
            f"Estimated looseness degree {severity.degree_percent:.1f} % (90 % interval {lo:.1f}–{hi:.1f} %; "
            f"probability of looseness {post.looseness_probability:.2f}) from this record alone."
        )
    base = severity.baseline
    if base and base.get("covered"):
        change = base["change"]
        ev.append(
            f"Against the turbine's own baseline ({base['records']} healthy records of operating class "
            f"{base['operating_class']}), the fault lines and bands changed "
            f"{'beyond' if base['significant'] else 'within'} "
            f"its scatter (χ² = {base['chi2']:.1f} over {base['dof']}, p = {base['p_value']:.2g}): a change of "
            f"{change['degree_percent']:.1f} % of looseness (90 % interval {change['interval_percent'][0]:.1f}–"
            f"{change['interval_percent'][1]:.1f} %). The state follows the change; the turbine's fixed "
            f"asymmetries are in the baseline and cancel."
        )
        if base.get("raised_by_change"):
            ev.append(
                f"The change is looseness with probability {base['looseness_probability']:.2f} and its interval "
                f"reaches the watch threshold: watch, though its median is below it."
            )
        if base.get("kept_by_record"):
            ev.append(
                f"The change is beyond the baseline's scatter and this record alone is {severity.single_record_state}: "
                f"watch, though the change's own degree is below the threshold (a change from the turbine's "
                f"baseline is weighed with the nominal templates' shapes, and it does not clear a record that "
                f"itself calls for a closer look)."
            )
        growth = base.get("trend")
        if growth and growth.get("growing"):
            ev.append(
                f"The change grows by {growth['slope_percent_per_day']:.2f} %/day over the last "
                f"{growth['points']} records (p = {growth['p_value']:.2g}), to about "
                f"{growth['projected_percent']:.0f} % in {growth['horizon_days']:.0f} days"
                + (": the state is raised one step." if base.get("raised_by_trend") else ".")
            )
    elif base:
        ev.append(
            f"The turbine's baseline does not cover this record: {base['reason']}; the state is this record's alone."
        )
    if severity.raised_by_risk:
        what = "the change's" if base and base.get("covered") else "the"
        ev.append(
            f"The median of {what} degree is below the watch threshold, but the degree reaches it with "
            f"probability {severity.exceedance['watch']:.2f}: watch, for a closer look (a later record, the "
            f"turbine's baseline) before the fault has time to grow."
        )
    if post.probability("unexplained") >= 0.5:
        ev.append(
            f"No modelled cause explains this record well (probability {post.probability('unexplained'):.2f} that "
            f"none does): that is a statement about the model (the gearbox, its path or a cause outside it differ "
            f"from the templates), not a fault; the state follows the evidence for looseness among the modelled "
            f"causes"
            + (
                ", which read alarm: watch, since an alarm needs a model that explains the record."
                if severity.capped_by_poor_fit
                else "."
            )
        )
    if severity.state is None:
        ev.append("No state: the record cannot carry a verdict until it is recorded again.")
    else:
        ev.append(f"State {severity.state} with probability {severity.confidence:.2f}.")
    planet = severity.planet
    if planet.get("observable") and planet.get("planets"):
        ev.append(
            f"The keyphasor places the fault on planet{'s' if len(planet['planets']) > 1 else ''} "
            f"{', '.join(map(str, planet['planets']))} (angle-profile correlation "
            f"{max(planet['correlation']):.2f}, {planet['margin']:.2f} above the next)."
        )
    return ev
