"""Plausible ranges of the lengths, speeds, masses and areas a user types, each with its
reason: a value outside is refused with a hint, because a unit slip (a stroke in
millimetres given as metres) otherwise runs and fails much later ("head did not stop").

Pure Python, no JAX: the command line checks its options with it while parsing.
"""

import dataclasses


@dataclasses.dataclass(frozen=True)
class PlausibleRange:
    """``low <= value <= high`` in ``unit`` (SI); ``slips`` are the units a person
    might have typed instead, as ``(name, factor to unit)``, offered as hints."""

    what: str
    unit: str
    low: float
    high: float
    reason: str
    slips: tuple[tuple[str, float], ...] = ()


RANGES = {
    "stroke_m": PlausibleRange(
        "helmet pad stroke",
        "m",
        0.002,
        0.15,
        "helmet liners are 10-60 mm thick and a pad's stroke is part of that",
        (("mm", 1e-3),),
    ),
    "speed_m_s": PlausibleRange(
        "head impact speed",
        "m/s",
        0.1,
        20.0,
        "sport impacts and helmet standards are 1-10 m/s (NFL tests 5.5-9.3 m/s); 20 m/s is a 20 m fall",
        (("km/h", 1 / 3.6),),
    ),
    "mass_kg": PlausibleRange(
        "head mass",
        "kg",
        0.5,
        30.0,
        "heads and headforms weigh 3-7 kg; a drop carriage adds a few kg",
        (("g", 1e-3),),
    ),
    "pad_area_m2": PlausibleRange(
        "loaded pad area",
        "m^2",
        1e-5,
        0.1,
        "a drop-test piece is 36 cm^2 and a whole helmet liner under 0.1 m^2",
        (("cm^2", 1e-4), ("mm^2", 1e-6)),
    ),
    "orifice_area_m2": PlausibleRange(
        "damper orifice area",
        "m^2",
        1e-9,
        1e-3,
        "a fluid damper's orifices are a few mm^2 (about 1e-5 m^2)",
        (("mm^2", 1e-6),),
    ),
    "hydraulic_constant_N_s2_m2": PlausibleRange(
        "fluid-damper hydraulic constant k_h",
        "N s^2 m^2",
        1e-13,
        10.0,
        "k_h = rho A_p^3 / (2 C_d^2) is 4e-13 to 1.4 for oils and water (800-1000 kg/m^3, C_d 0.6-1) through "
        "pistons of 1e-5 to 0.1 m^2; the default, a 40 mm bore, is 1.8e-6",
    ),
    "log_speed_sd": PlausibleRange(
        "log-speed standard deviation",
        "[-]",
        1e-6,
        5.0,
        "5 spreads speeds by a factor of 150 per standard deviation, past any sport's range; below 1e-6 every "
        "speed is the median",
    ),
}
"""Quantity -> its plausible range; CLI options and config keys name their quantity."""


def implausible(quantity: str, value: float) -> str | None:
    """``None`` if ``value`` [SI] is a plausible ``quantity`` (a key of :data:`RANGES`),
    else a message saying why not and, when a unit slip explains it, what was meant."""
    r = RANGES[quantity]
    if r.low <= value <= r.high:
        return None
    message = f"{value:g} {r.unit} is not a plausible {r.what} ({r.low:g} to {r.high:g} {r.unit}: {r.reason})"
    for unit, factor in r.slips:
        if r.low <= value * factor <= r.high:
            return message + f"; did you mean {value * factor:.4g} {r.unit} ({value:g} {unit})?"
    return message


CONFIG_KEYS = {
    ("scenario", "rigid_mass_kg"): "mass_kg",
    ("scenario", "speeds_m_s"): "speed_m_s",
    ("design", "min_stroke_m"): "stroke_m",
    ("design", "max_stroke_m"): "stroke_m",
    ("design", "initial_stroke_m"): "stroke_m",
    ("design", "initial_area_m2"): "orifice_area_m2",
    ("design", "hydraulic_constant_N_s2_m2"): "hydraulic_constant_N_s2_m2",
    ("robust", "median_speed_m_s"): "speed_m_s",
    ("robust", "min_speed_m_s"): "speed_m_s",
    ("robust", "max_speed_m_s"): "speed_m_s",
    ("robust", "log_speed_sd"): "log_speed_sd",
}
"""``helmetopt optimize`` config keys ``(section, key)`` -> their quantity. An
``initial_*`` value of 0 means "automatic" and is not checked."""


def implausible_config(config) -> list[tuple[str, str]]:
    """``("[section] key", message)`` for every entry of :data:`CONFIG_KEYS` in
    ``config`` (a :class:`helmetopt.optimize.settings.StudySettings`) that is not plausible."""
    problems = []
    for (section, key), quantity in CONFIG_KEYS.items():
        value = getattr(getattr(config, section), key)
        for entry in value if isinstance(value, (tuple, list)) else (value,):
            if entry == 0 and key.startswith("initial_"):
                continue
            if (message := implausible(quantity, entry)) is not None:
                problems.append((f"[{section}] {key}", f"= {entry:g}: {message}"))
    return problems
