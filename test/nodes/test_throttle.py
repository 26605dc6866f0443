"""WarnThrottle: one warning a period, decided before the logger is called."""

from umanip_ros.nodes import throttle
from umanip_ros.nodes.throttle import WarnThrottle


class Logger:
    def __init__(self):
        self.lines = []

    def warning(self, message):
        self.lines.append(message)


def test_one_warning_a_period_however_many_calls(monkeypatch):
    now = {'ns': 10 ** 12}
    monkeypatch.setattr(throttle.time, 'monotonic_ns', lambda: now['ns'])
    logger = Logger()
    warn = WarnThrottle(logger, 5.0)
    assert warn('bad input 1')
    for k in range(1000):               # a flood at 1 kHz for a second: the logger never hears it
        now['ns'] += 1_000_000
        assert not warn(f'bad input {k + 2}')
    now['ns'] += 4 * 10 ** 9            # 5 s after the first
    assert warn('bad input again')
    assert logger.lines == ['bad input 1', 'bad input again']
