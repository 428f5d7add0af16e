"""A warning that repeats on every frame, said at most once a period with its count."""

import time


class CountedWarning:
    """
    A recurring warning, said at most once per ``period_s`` (wall time).

    Each line says how often it happened since the last one, and the range of a number
    that goes with it.

    rclpy's ``throttle_duration_sec`` drops the repeats unseen: 180 warnings in ten
    minutes read as a few, and the worst of them is lost. Here the line says
    ``skin data 0.021-0.140 s old: zero velocity (37 times in 1.0 s)``.

    A state (no tile near, stale data) is said once as it begins and then at most once a
    ``period_s``: with ``gap_s``, an occurrence after none for that long begins the state
    again and is said at once.
    """

    def __init__(self, logger, period_s=1.0, clock=time.monotonic, gap_s=None, digits=3,
                 level='warn'):
        self.logger, self.period_s, self.clock, self.gap_s = logger, period_s, clock, gap_s
        self.level = level      # 'warn', or 'info' for a state that is no fault
        self.digits = digits       # of the value's range in the line
        self.said_s = None
        self.last_s = None
        self.count = 0
        self.low = self.high = None

    def __call__(self, template, value=None):
        """
        Count one occurrence; say it if the period has passed.

        ``template`` has ``{}`` where the value (or the range of the values counted
        since the last line) goes.
        """
        self.count += 1
        if value is not None:
            self.low = value if self.low is None else min(self.low, value)
            self.high = value if self.high is None else max(self.high, value)
        now = self.clock()
        began = (self.gap_s is not None and self.last_s is not None
                 and now - self.last_s > self.gap_s)
        self.last_s = now
        if self.said_s is not None and now - self.said_s < self.period_s and not began:
            return False
        text = (template.format(_range(self.low, self.high, self.digits)) if value is not None
                else template)
        if self.said_s is not None and self.count > 1:
            text += f' ({self.count} times in {now - self.said_s:.1f} s)'
        # a call site each: rclpy's logger refuses one whose severity changes
        if self.level == 'info':
            self.logger.info(text)
        else:
            self.logger.warn(text)
        self.said_s, self.count, self.low, self.high = now, 0, None, None
        return True


def _range(low, high, digits=3):
    low, high = f'{low:.{digits}f}', f'{high:.{digits}f}'
    return low if low == high else f'{low}-{high}'


class CountedWarnings:
    """One CountedWarning per distinct text: each kind of bad input said once a period."""

    MAX_KINDS = 100     # hostile input could make every text new: forget them past this

    def __init__(self, logger, period_s=1.0, clock=time.monotonic, gap_s=None):
        self.logger, self.period_s, self.clock, self.gap_s = logger, period_s, clock, gap_s
        self.kinds = {}

    def __call__(self, text):
        warning = self.kinds.get(text)
        if warning is None:
            if len(self.kinds) >= self.MAX_KINDS:
                self.kinds.clear()
            warning = self.kinds[text] = CountedWarning(self.logger, self.period_s, self.clock,
                                                        self.gap_s)
        return warning(text)
