"""How fast the machine was while a benchmark ran: a fixed workload's time, and the hypervisor's
share of the CPU time.

On a shared virtual machine the same code runs at different speeds from one hour to the next
(the neighbours of its cores, the host's other guests).  A benchmark prints these two figures
beside its own, at its start and at its end, so that a reader can tell a slow machine from slow
code: when the workload took twice as long as on another day, so did everything else.
"""

import timeit

#: What :func:`reference_ms` times.
REFERENCE = '10^6 additions in a Python loop'


def _workload():
    total = 0
    for i in range(1_000_000):
        total += i
    return total


def reference_ms(repeat=5):
    """Milliseconds the fixed single-threaded workload takes, the best of ``repeat`` runs."""
    return min(timeit.repeat(_workload, number=1, repeat=repeat)) * 1e3


def cpu_times(path='/proc/stat'):
    """``(total, steal)``: the jiffies of all CPUs since boot and those the hypervisor took
    (steal), or None where the file is missing or not Linux's."""
    try:
        with open(path) as f:
            fields = f.readline().split()
    except OSError:
        return None
    if len(fields) < 9 or fields[0] != 'cpu':
        return None
    # user nice system idle iowait irq softirq steal (guest time is counted in user already)
    values = [int(v) for v in fields[1:9]]
    return sum(values), values[7]


def steal_share(before, after):
    """The hypervisor's share of the CPU time between two :func:`cpu_times`, or None."""
    if before is None or after is None or after[0] <= before[0]:
        return None
    return (after[1] - before[1]) / (after[0] - before[0])


class Machine:
    """The reference workload timed at construction and again at :meth:`report`, and the steal
    share in between."""

    def __init__(self):
        self.start_ms = reference_ms()
        self._times = cpu_times()

    def report(self):
        """``(figures, line)``: a dict for a JSON file and one line to print."""
        end_ms = reference_ms()
        share = steal_share(self._times, cpu_times())
        figures = {'reference': REFERENCE, 'start_ms': round(self.start_ms, 1),
                   'end_ms': round(end_ms, 1),
                   'steal': None if share is None else round(share, 4)}
        line = (f'the machine: {REFERENCE} took {self.start_ms:.1f} ms at the start and '
                f'{end_ms:.1f} ms at the end (best of 5)')
        if share is not None:
            line += f'; the hypervisor took {100 * share:.1f} % of the CPU time in between'
        return figures, line
