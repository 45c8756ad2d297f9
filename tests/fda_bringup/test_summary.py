"""Summaries are computed by step index: a message missing from the bag never shifts the rest."""
import numpy as np
import pytest

pytest.importorskip('rclpy')
from fda_bringup.bag import BagRecorder  # noqa: E402
from fda_bringup.scenario import parse_scenario  # noqa: E402
from fda_bringup.summary import run_arrays, summarize  # noqa: E402
from fda_msgs.msg import ControlCommand, FaultStatus, PlantOutput  # noqa: E402
from fda_ros.topics import COMMAND, FAULT_STATUS, PLANT_OUTPUT, TYPES  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402


def test_a_gap_in_the_bag_stays_a_gap(tmp_path):
    topics = {t: TYPES[t] for t in (PLANT_OUTPUT, FAULT_STATUS, COMMAND)}
    rec = BagRecorder(tmp_path / 'bag', topics)
    n = 6
    for k in range(n + 1):
        out = PlantOutput(step=k, y=[float(k)], u_applied=[0.0], final=k == n)
        out.header.stamp.sec = k
        rec.write(PLANT_OUTPUT, k * 10, serialize_message(out))
        if k != 3:  # the status of step 3 was lost
            rec.write(FAULT_STATUS, k * 10 + 1, serialize_message(
                FaultStatus(step=k, metric=0.1 * k, threshold=1.0, window=5,
                            y_desired=[float(k) + 0.5])))
        if k < n:
            rec.write(COMMAND, k * 10 + 2, serialize_message(ControlCommand(step=k, u=[1.0])))
    rec.close()
    arrays = run_arrays(tmp_path / 'bag')
    assert arrays['recording_gaps'] == {FAULT_STATUS: 1}
    assert np.isnan(arrays['metric'][3]) and arrays['metric'][4] == pytest.approx(0.4)
    err = arrays['y_desired'][:, 0] - arrays['y'][:, 0]
    np.testing.assert_allclose(np.delete(err, 3), 0.5)  # aligned by step, not by position
    summary = summarize(parse_scenario(f'steps: {n}\n'), arrays, mode='lockstep', wall_s=1.0,
                        bag='x')
    assert summary['rms_error'] == pytest.approx(0.5)
    assert summary['recording_gaps'] == {FAULT_STATUS: 1}
    assert summary['steps'] == n and summary['bounded'] is True
    assert summary['steps_per_s'] == pytest.approx(n / n)  # stamps 0 s .. n s
