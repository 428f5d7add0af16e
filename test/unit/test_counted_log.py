"""CountedWarning: a warning of every frame said once a period, with its count and range."""

from skin_reflex.core.counted_log import CountedWarning, CountedWarnings


class Lines:
    """A logger that keeps its lines (CountedWarning needs only warn)."""

    def __init__(self):
        self.lines = []

    def warn(self, text):
        self.lines.append(text)


def test_repeats_within_the_period_are_counted_into_the_next_line():
    logger, now = Lines(), [0.0]
    warning = CountedWarning(logger, period_s=1.0, clock=lambda: now[0])
    for k in range(180):              # 180 frames in 1.8 s, ages 0.020 to 0.199 s
        now[0] = k * 0.01
        warning('skin data {} s old: zero velocity', 0.02 + k * 0.001)
    assert logger.lines == [
        'skin data 0.020 s old: zero velocity',
        'skin data 0.021-0.120 s old: zero velocity (100 times in 1.0 s)']
    now[0] = 5.0
    warning('skin data {} s old: zero velocity', 0.3)
    assert logger.lines[-1] == 'skin data 0.121-0.300 s old: zero velocity (80 times in 4.0 s)'


def test_a_warning_without_a_value_is_said_as_it_is():
    logger, now = Lines(), [0.0]
    warning = CountedWarning(logger, clock=lambda: now[0])
    warning('no tile: no motion {}')
    now[0] = 0.5
    warning('no tile: no motion {}')
    now[0] = 1.0
    warning('no tile: no motion {}')
    assert logger.lines == ['no tile: no motion {}', 'no tile: no motion {} (2 times in 1.0 s)']


def test_each_kind_of_warning_has_its_own_period():
    logger, now = Lines(), [0.0]
    warnings = CountedWarnings(logger, clock=lambda: now[0])
    for _ in range(3):
        warnings('skin frame ignored: 2 units, 3 units known')
        warnings('skin frame ignored: shape (3, 2), 3 axes per unit expected')
    assert logger.lines == ['skin frame ignored: 2 units, 3 units known',
                            'skin frame ignored: shape (3, 2), 3 axes per unit expected']


def test_a_state_is_said_as_it_begins_then_every_period_while_it_lasts():
    # issue #20: a mixer resting outside every tile said so every second, for ever
    logger, now = Lines(), [0.0]
    warning = CountedWarning(logger, period_s=10.0, clock=lambda: now[0], gap_s=1.0)
    for k in range(2500):             # 25 s of frames at 100 Hz, all in the state
        now[0] = k * 0.01
        warning('the nearest tile is 0.62 rad away: no motion')
    assert len(logger.lines) == 3, logger.lines      # at 0, 10 and 20 s
    assert logger.lines[1].endswith('(1000 times in 10.0 s)')
    now[0] = 25.5                     # within the gap: the same state, not said
    warning('the nearest tile is 0.62 rad away: no motion')
    assert len(logger.lines) == 3
    now[0] = 29.0                     # after 3.5 s without: it begins again, said at once
    warning('the nearest tile is 0.62 rad away: no motion')
    assert len(logger.lines) == 4
