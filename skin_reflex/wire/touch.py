"""
A touch for the sim's virtual hands: kuka_sim's ``~/touch`` message and its touch scripts.

YAML, one touch or a list of them (``{touches: [...]}`` too): ``units`` (a unit id or a
list), ``at_s`` (after the script starts, or now for ``~/touch``; 0), ``distance_mm``
(1.0, at most 30), ``duration_s`` (1.0), ``follow`` (the hand follows the unit, true),
``temperature_c`` (31.0), ``tap`` (a vibration tap instead of a hand, false). For
example ``{units: [11], distance_mm: 1.0, duration_s: 2.0}``.
"""

from dataclasses import dataclass

from skin_reflex.wire.yaml_text import load_yaml_text, read_yaml_file
import yaml


class TouchScriptError(ValueError):
    """A touch script that cannot be played; the message says which event and why."""


@dataclass
class TouchEvent:
    """One scripted touch: hands on units at a time, for a while (or a tap)."""

    units: tuple
    at_s: float = 0.0       # after the script starts (for a ~/touch message: now)
    distance_mm: float = 1.0
    duration_s: float = 1.0
    follow: bool = True
    temperature_c: float = 31.0
    tap: bool = False


def load_touch_script(path_or_text, known_units=None):
    """Return the TouchEvents of a YAML touch script (a file path or the YAML text)."""
    if '\n' in str(path_or_text) or str(path_or_text).lstrip().startswith(('[', '{')):
        data = load_yaml_text(path_or_text, 'touch script', TouchScriptError)
    else:
        data = read_yaml_file(path_or_text, 'touch script', TouchScriptError)
    events_raw = data.get('touches') if isinstance(data, dict) else data
    if not isinstance(events_raw, list):
        raise TouchScriptError('a touch script is a list of touches (or {touches: [...]})')
    events = []
    for n, raw in enumerate(events_raw):
        try:
            if not isinstance(raw, dict):
                raise TypeError('is not a mapping')
            raw = dict(raw)
            units = raw.pop('units', raw.pop('unit', None))
            unknown = set(raw) - set(TouchEvent.__dataclass_fields__)
            if unknown:
                raise TypeError(f'has unknown keys {sorted(map(str, unknown))}')
            if units is None or units == []:
                raise ValueError('names no units (units: [11])')
            units = tuple(int(u) for u in (units if isinstance(units, list) else [units]))
            event = TouchEvent(units, **raw)
            event.at_s, event.distance_mm = float(event.at_s), float(event.distance_mm)
            event.duration_s = float(event.duration_s)
            if event.at_s < 0 or event.duration_s <= 0 or not 0 <= event.distance_mm <= 30:
                raise ValueError('needs at_s >= 0, duration_s > 0 and 0 <= distance_mm <= 30')
            if known_units is not None and not set(units) <= set(known_units):
                raise ValueError(f'names units {sorted(set(units) - set(known_units))} '
                                 f'the robot does not have (its units: '
                                 f'{sorted(known_units)})')
        except (TypeError, ValueError) as err:
            raise TouchScriptError(f'touch {n}: {err}') from None
        events.append(event)
    return sorted(events, key=lambda e: e.at_s)


def touch_result_yaml(accepted, su_ids, touches=0, error=None):
    """Return kuka_sim's ``~/touch_result`` text: what became of the last touch."""
    result = {'accepted': bool(accepted), 'touches': int(touches), 'error': error,
              'robot_units': [int(u) for u in su_ids]}
    return yaml.safe_dump(result, default_flow_style=True, width=1 << 16).strip()


def touch_yaml(units, distance_mm=1.0, duration_s=1.0, **extra):
    """Return the ~/touch message text for a touch of some units."""
    return yaml.safe_dump({'units': list(units), 'distance_mm': distance_mm,
                           'duration_s': duration_s, **extra}, default_flow_style=True).strip()
