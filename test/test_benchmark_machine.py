"""The benchmarks' account of the machine (scripts/machine.py): the reference workload's time
and the hypervisor's share of the CPU time, from /proc/stat or nothing."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'scripts'))
import machine  # noqa: E402


def _stat(tmp_path, first_line):
    path = tmp_path / 'stat'
    path.write_text(first_line + '\ncpu0 1 2 3 4 5 6 7 8 0 0\n')
    return path


def test_cpu_times_sums_the_first_eight_fields_and_takes_steal(tmp_path):
    # user nice system idle iowait irq softirq steal guest guest_nice
    path = _stat(tmp_path, 'cpu  100 10 20 800 5 0 5 60 40 0')
    assert machine.cpu_times(path) == (1000, 60)


@pytest.mark.parametrize('text', ['', 'intr 1 2 3', 'cpu 1 2 3'])
def test_cpu_times_is_none_for_what_is_not_linux_proc_stat(tmp_path, text):
    assert machine.cpu_times(_stat(tmp_path, text)) is None
    assert machine.cpu_times(tmp_path / 'missing') is None


def test_steal_share_is_the_steal_of_the_time_in_between():
    assert machine.steal_share((1000, 60), (1400, 80)) == pytest.approx(0.05)
    assert machine.steal_share(None, (1400, 80)) is None
    assert machine.steal_share((1000, 60), (1000, 60)) is None


def test_the_report_names_the_workload_and_both_times(monkeypatch):
    times = iter([(1000, 0), (3000, 20)])
    monkeypatch.setattr(machine, 'cpu_times', lambda: next(times))
    figures, line = machine.Machine().report()
    assert figures['start_ms'] > 0 and figures['end_ms'] > 0 and figures['steal'] == 0.01
    assert machine.REFERENCE in line and '1.0 % of the CPU time' in line
