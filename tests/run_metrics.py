"""Figures of an offline run (``fda_bringup.simulate.simulate`` output) the regulator tests
check: the RMS tracking error after the first fault, and boundedness."""
import math

import numpy as np


def rms_after_fault(out, scenario):
    first = min(f.onset for f in scenario.failures)
    err = (out['y_desired'] - out['y'])[first + 1:]
    return math.sqrt(float(np.mean(np.sum(err ** 2, axis=1))))


def bounded(out, scenario):
    return bool(np.all(np.abs(out['y']) < scenario.plant.output_limit))
