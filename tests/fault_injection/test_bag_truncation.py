"""Bags truncated at random byte offsets (seeded): every one opens without an exception and
gives back a prefix of the complete bag, up to its last complete chunk."""
import shutil

import numpy as np
import pytest

pytest.importorskip('rclpy')
from fi_graph import write_scenario  # noqa: E402

CUTS = 40


def test_truncated_bags_give_back_a_prefix(tmp_path, fault_ledger):
    from fda_bringup.bag import BagReadError, read_mcap_tolerant, read_raw
    from fda_bringup.run import main as run_main
    scenario = write_scenario(tmp_path, steps=400)
    out = tmp_path / 'run'
    assert run_main(['--scenario', str(scenario), '--out', str(out), '--no-plots',
                     '--in-process']) == 0
    (mcap,) = (out / 'bag').glob('*.mcap')
    data = mcap.read_bytes()
    # the complete file read the same way (file order, not log order): the reference
    full, _, _, _ = read_mcap_tolerant(mcap, None)
    assert len(full) == len(read_raw(out / 'bag')[0])
    rng = np.random.default_rng(2026)
    offsets = sorted({0, 1, 8, len(data) - 1, *map(int, rng.integers(0, len(data), CUTS))})
    counts, errors, not_prefix, crashed = [], 0, 0, []
    for i, offset in enumerate(offsets):
        cut = tmp_path / f'cut{i}' / 'bag'
        cut.mkdir(parents=True)
        shutil.copy(out / 'bag' / 'metadata.yaml', cut)   # as a killed run leaves it: no
        (cut / mcap.name).write_bytes(data[:offset])      # summary, maybe half a chunk
        try:
            messages, _, note = read_raw(cut)
        except BagReadError:
            errors += 1       # nothing complete yet: the one-line error of the scripts
            counts.append(0)
            continue
        except Exception as err:  # noqa: BLE001 - what the test is after
            crashed.append(f'{offset}: {type(err).__name__}: {err}')
            continue
        counts.append(len(messages))
        not_prefix += messages != full[:len(messages)]
        assert note, offset
    # the count grows with the offset, and a cut before the first chunk ends gives nothing
    monotone = counts == sorted(counts)
    survived = not crashed and not not_prefix and monotone
    fault_ledger.record(
        f'bag truncated at {len(offsets)} seeded offsets', survived=survived,
        detail=f'{len(data)} bytes, {len(full)} messages; recovered {min(counts)}..'
        f'{max(counts)}; {errors} cuts before the first complete chunk (one-line error); '
        f'{len(crashed)} exceptions')
    assert not crashed, crashed
    assert not_prefix == 0 and monotone
    assert 0 < max(counts) <= len(full) and counts[0] == 0   # offset 0: nothing
    shutil.rmtree(out / 'plots', ignore_errors=True)
