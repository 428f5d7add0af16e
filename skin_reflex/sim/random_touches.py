"""
Random touch scripts: the stimuli of the at-rest property ("at rest, the arm rests").

A script is a list of ``wire.touch.TouchEvent``, as kuka_sim plays them: hands of four
kinds on any units, overlapping, their durations log-uniform between a least and a most:

- ``proximity``: a hand at the ambient temperature, 0.3 to 30 mm in front of the units
  (log-uniform; closer than about 2 mm is a touch);
- ``warm`` and ``cold``: a hand of 30 to 37 or 5 to 20 deg C, as close (it warms or
  chills a unit within 10 mm);
- ``tap``: an impact on the units.
"""

import math

from skin_reflex.wire.touch import TouchEvent

KINDS = ('proximity', 'warm', 'cold', 'tap')
AMBIENT_C = 25.0      # the sim's (sim.skin.SimulatedSkin's ambient_c)
# a hand's distance, log-uniform: about two in five closer than the 350 ticks of a touch
MIN_DISTANCE_MM, MAX_DISTANCE_MM = 0.3, 30.0


def random_touch_script(rng, su_ids, length_s, min_duration_s=0.01, max_duration_s=60.0,
                        max_events=8):
    """
    Return a random script of 1 to max_events touches, sorted by their start.

    Each starts within ``length_s`` and ends by then (its duration cut to fit, never below
    ``min_duration_s``); a unit or several (up to 3) per touch.
    """
    events = []
    for _ in range(int(rng.integers(1, max_events + 1))):
        kind = KINDS[int(rng.integers(len(KINDS)))]
        at_s = float(rng.uniform(0.0, max(length_s - min_duration_s, 0.0)))
        duration_s = math.exp(rng.uniform(math.log(min_duration_s), math.log(max_duration_s)))
        duration_s = max(min(duration_s, length_s - at_s), min_duration_s)
        units = tuple(int(u) for u in rng.choice(su_ids, int(rng.integers(1, 4)),
                                                 replace=False))
        temperature_c = {'warm': rng.uniform(30.0, 37.0), 'cold': rng.uniform(5.0, 20.0)}.get(
            kind, AMBIENT_C)
        events.append(TouchEvent(units, at_s=round(at_s, 3),
                                 distance_mm=round(math.exp(rng.uniform(
                                     math.log(MIN_DISTANCE_MM), math.log(MAX_DISTANCE_MM))), 2),
                                 duration_s=round(duration_s, 3), follow=bool(rng.random() < 0.8),
                                 temperature_c=round(float(temperature_c), 2),
                                 tap=kind == 'tap'))
    return sorted(events, key=lambda e: e.at_s)


def script_yaml_events(events):
    """Return a script's events as the mappings of its YAML (``wire.touch``'s format)."""
    return [{'units': list(e.units), 'at_s': e.at_s, 'distance_mm': e.distance_mm,
             'duration_s': e.duration_s, 'follow': e.follow, 'temperature_c': e.temperature_c,
             'tap': e.tap} for e in events]
