"""Which planet is loose: the record's angle profile against the template's, planet by planet.

:func:`locate_loose_planet` scores each planet's turn of a template's profile; :func:`locate` is what a
diagnosis says of it: which planet(s) the nearest looseness template, turned to the best one, names, once
the causes say that some planet stands out. Only a keyphasor (a tacho pulse marking planet 1 passing the sensor) makes
the planets separable: at constant speed a single ring sensor sees the same
line amplitudes whichever planet is loose; only the phase differs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..signal.order_tracking import ANGLE_PROFILE_BINS
from .analysis import Analysis
from .causes import CausePosterior, weighted_median
from .templates import TEMPLATE_PLANET, TemplateBank


def locate_loose_planet(record_profile: np.ndarray, template_profile: np.ndarray, planets: int) -> dict[str, Any]:
    """Which planet's passing the record's angle profile matches: the template's (planet 1) shifted by n−1 planets.

    Planet n reaches the sensor 1/N turn × (n − 1) earlier than planet 1, so
    its signature is the template's rolled by −(n − 1) N-th turns. Returns the
    planet, the correlation of each candidate, and the margin of the best.
    """
    step = ANGLE_PROFILE_BINS // planets
    scores = []
    for n in range(planets):
        candidate = np.roll(template_profile, -n * step)
        denom = np.linalg.norm(candidate) * np.linalg.norm(record_profile)
        scores.append(float(np.dot(candidate, record_profile) / denom) if denom > 0 else 0.0)
    best = int(np.argmax(scores))
    ranked = sorted(scores, reverse=True)
    return {"planet": best + 1, "correlation": scores, "margin": ranked[0] - ranked[1]}


def locate(analysis: Analysis, bank: TemplateBank, post: CausePosterior, state: str) -> dict[str, Any]:
    """Which planet(s) stand out, and so would be the loose ones: only with a keyphasor (the record's
    ``angle_profile``), and only when some planet stands out.

    The record's angle profile is compared with the nearest one-planet and two-planet looseness templates
    turned to each planet in turn (planet-separated synchronous averaging: the envelope averaged over the
    carrier angle that the keyphasor gives). A planet carrying less than its share for another reason
    (a pin error) stands out the same way; the causes say which reading is the more probable.
    """
    profile = analysis.features.get("angle_profile")
    if profile is None:
        return {
            "planets": None,
            "observable": False,
            "reason": "one ring sensor at constant speed without a keyphasor cannot tell which planet is loose",
        }
    if post.probability("healthy") >= 0.5 or post.probability("looseness_all") >= 0.5:
        return {"planets": None, "observable": True, "reason": "no planet stands out to locate"}
    n = bank.gearbox.gears.planets
    two = post.probability("looseness_2") > post.probability("looseness_1")
    members = bank.member("looseness", 2 if two and n > 2 else 1)
    eta = bank.nominal_eta
    degree = weighted_median(post.degree_grid[1:], post.degree_posterior[1:])
    nearest = min(members, key=lambda m: abs(m["degree"] - degree))
    template = np.asarray(nearest["by_eta"][eta]["angle_profile"])
    found = locate_loose_planet(np.asarray(profile), template, n)
    first = found["planet"]
    planets = sorted(((first - 1 + p - 1) % n) + 1 for p in nearest["planets"])
    return {
        "planets": planets,
        "observable": True,
        "correlation": found["correlation"],
        "margin": found["margin"],
        "reference": f"a tacho pulse marks planet {TEMPLATE_PLANET} passing the sensor",
    }
