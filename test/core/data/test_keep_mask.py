"""The keep mask file: a round trip, and a file that is not one."""

import numpy as np
import pytest

from umanip_ros.core.data import keep_mask
from umanip_ros.core.data.dataset import Dataset
from umanip_ros.core.errors import DataError


def test_a_keep_mask_round_trips_and_names_the_bags(tmp_path):
    ds = Dataset(np.zeros((5, 2)), np.zeros((5, 2)), np.array([0, 0, 1, 1, 1]),
                 np.array([10, 20, 10, 30, 40]) + 1_700_000_000_000_000_000,
                 sources=['/s/demo_000', '/s/rec_1.mcap'])
    keep = np.array([True, False, True, True, False])
    path = keep_mask.write_keep_mask(tmp_path / keep_mask.KEEP_MASK, ds, keep)
    assert path.read_text().splitlines()[:3] == [
        'demonstration,bag,stamp_ns,kept', '0,demo_000,1700000000000000010,1',
        '0,demo_000,1700000000000000020,0']
    mask = keep_mask.read_keep_mask(path)
    np.testing.assert_array_equal(mask['demonstration'], ds.episodes)
    np.testing.assert_array_equal(mask['stamp_ns'], ds.stamps_ns)
    np.testing.assert_array_equal(mask['kept'], keep)
    assert mask['bag'] == ['demo_000'] * 2 + ['rec_1'] * 3
    with pytest.raises(DataError, match='keep'):
        keep_mask.write_keep_mask(tmp_path / 'x.csv', ds, keep[:4])


@pytest.mark.parametrize('text, expected', [
    ('a,b\n1,2\n', 'expected the columns'),
    ('demonstration,bag,stamp_ns,kept\n0,demo_000,x,1\n', 'integers'),
    ('demonstration,bag,stamp_ns,kept\n0,demo_000,1\n', 'expected rows'),
])
def test_a_file_that_is_not_a_keep_mask_is_named(tmp_path, text, expected):
    (tmp_path / 'm.csv').write_text(text)
    with pytest.raises(DataError, match=f'm.csv: .*{expected}'):
        keep_mask.read_keep_mask(tmp_path / 'm.csv')
    with pytest.raises(DataError, match='cannot read'):
        keep_mask.read_keep_mask(tmp_path / 'missing.csv')
