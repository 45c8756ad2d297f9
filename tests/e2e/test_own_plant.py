"""A plant the project has never seen, end to end (issue 19): the pendulum behind the generic
bridge excited, identified, run under nominal control and accommodated under an added
friction, as a user types the commands (fda_experiments.own_plant, README "Your own plant")."""
import json
import pathlib
import subprocess
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_the_whole_path_holds_its_acceptance_with_every_node_its_own_process(tmp_path):
    # --quick: 1,000 samples of excitation, 800-step runs (the failure at step 500), seed 0;
    # the closed-loop runs one process a node (the in-process graph: the next test)
    proc = subprocess.run([sys.executable, '-m', 'fda_experiments.own_plant', '--quick',
                           '--processes', '--work', str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    results = json.loads((tmp_path / 'results.json').read_text())
    assert len(results['checks']) == 4 and all(c['holds'] for c in results['checks'])
    nominal, tde = results['runs']['nominal-seed0'], results['runs']['tde-seed0']
    assert nominal['steps'] == tde['steps'] == 800
    assert tde['bounded'] and tde['rms_after'] * 3 <= nominal['rms_after']
    assert (tmp_path / 'identify' / 'nominal_model.yaml').is_file()
    assert (tmp_path / 'own_plant' / 'response.png').is_file()
    assert {p.name for p in (tmp_path / 'tde-seed0' / 'logs').iterdir()} >= {
        'bridge.log', 'pendulum_driver.log', 'regulator.log'}


def test_the_pendulum_graph_in_one_process_records_the_driver_topics(tmp_path):
    from fda_bringup.bag import read_bag
    out = tmp_path / 'run'
    proc = subprocess.run(['bash', str(ROOT / 'scripts' / 'run.sh'), '--scenario',
                           'own_pendulum_added_friction', '--hardware', '--steps', '150',
                           '--no-plots', '--out', str(out)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert 'hardware mode (bridge + simulated driver)' in proc.stdout
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['steps'] == 150 and summary['bounded']
    topics = read_bag(out / 'bag')
    angles = np.degrees([m.position[0] for _, m in topics['joint_states']])
    torques = np.array([m.data[0] for _, m in topics['effort_controller/commands']])
    assert len(angles) > 140 and len(torques) > 140
    assert np.all(np.abs(torques) <= 4.0) and np.max(np.abs(angles)) > 5.0   # it swings
    assert {tuple(m.name) for _, m in topics['joint_states']} == {('pendulum_joint',)}


def test_a_bad_bridge_file_is_one_line_naming_the_file_and_the_field(tmp_path):
    bad = tmp_path / 'bridge.yaml'
    bad.write_text((ROOT / 'config' / 'bridges' / 'pendulum.yaml').read_text().replace(
        'limits: [-4.0, 4.0]', 'limits: [4.0, -4.0]'))
    proc = subprocess.run(['bash', str(ROOT / 'scripts' / 'identify.sh'), '--excite',
                           '--bridge', str(bad), '--driver', 'pendulum', '--out',
                           str(tmp_path / 'x')], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and 'limits' in lines[0]
