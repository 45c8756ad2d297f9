"""fda_experiments.campaign: tasks in this process, on a process pool and on a local Dask
cluster give the same results; as completed or in task order; a task's exception surfaces with
its message; plain progress lines where stderr is no terminal."""
import argparse
import os
import time

import numpy as np
import pytest
from fda_experiments.campaign import (Campaign, CampaignError, add_cluster_argument,
                                      cluster_address, run_tasks)

INIT_VARIABLE = 'FDA_TEST_CAMPAIGN_INIT'


def draw(seed: int, delay: float = 0.0) -> float:
    """A figure that depends on the seed only (a norm of normal draws), after ``delay`` s."""
    time.sleep(delay)
    return float(np.linalg.norm(np.random.default_rng(seed).normal(size=1000)))


def divide(a: float, b: float) -> float:
    return a / b


def mark_process() -> None:
    os.environ[INIT_VARIABLE] = str(os.getpid())


def initialized() -> str | None:
    return os.environ.get(INIT_VARIABLE)


TASKS = [(seed,) for seed in range(12)]


def test_the_pool_gives_the_results_of_this_process_in_task_order():
    here = run_tasks(draw, TASKS, jobs=1, desc='draw', quiet=True)
    assert here == [draw(*task) for task in TASKS]
    assert run_tasks(draw, TASKS, jobs=2, desc='draw', quiet=True) == here


def test_results_come_as_they_complete_with_their_index():
    with Campaign(jobs=2, quiet=True) as campaign:
        order = [i for i, _ in campaign.run(draw, [(0, 1.0), (1, 0.0), (2, 0.0)], desc='d')]
    assert sorted(order) == [0, 1, 2] and order[-1] == 0     # the slow one last


@pytest.mark.parametrize('jobs', [1, 2])
def test_an_exception_in_a_task_surfaces_with_its_type_and_message(jobs):
    with pytest.raises(ZeroDivisionError, match='division by zero'):
        run_tasks(divide, [(1.0, 2.0), (1.0, 0.0), (3.0, 1.0)], jobs=jobs, desc='div',
                  quiet=True)


def test_the_initializer_runs_in_every_process_that_runs_tasks(monkeypatch):
    monkeypatch.delenv(INIT_VARIABLE, raising=False)
    pids = run_tasks(initialized, [()] * 6, jobs=2, desc='init', initializer=mark_process,
                     quiet=True)
    assert None not in pids and str(os.getpid()) not in pids
    assert initialized() is None          # not in this process: the pool's
    assert run_tasks(initialized, [()], jobs=1, desc='init', initializer=mark_process,
                     quiet=True) == [str(os.getpid())]


def test_a_local_cluster_gives_the_pool_results_and_surfaces_an_exception(monkeypatch):
    monkeypatch.delenv(INIT_VARIABLE, raising=False)
    before = dict(os.environ)
    pool = run_tasks(draw, TASKS, jobs=2, desc='draw', quiet=True)
    with Campaign(jobs=2, cluster='local', initializer=mark_process, quiet=True) as campaign:
        assert campaign.workers == 2
        assert campaign.address.startswith('tcp://127.0.0.1:')
        dask = dict(campaign.run(draw, TASKS, desc='draw'))
        assert [dask[i] for i in range(len(TASKS))] == pool
        pids = dict(campaign.run(initialized, [()] * 4, desc='init'))
        assert None not in pids.values() and str(os.getpid()) not in pids.values()
        with pytest.raises(ZeroDivisionError, match='division by zero'):
            list(campaign.run(divide, [(1.0, 0.0)], desc='div'))
    assert dict(os.environ) == before     # the nanny's thread caps did not stay here


def test_plain_progress_lines_when_stderr_is_no_terminal(capsys, monkeypatch):
    monkeypatch.delenv('FDA_PROGRESS', raising=False)
    with Campaign(jobs=1) as campaign:
        results = dict(campaign.run(draw, TASKS[:3], desc='draws', unit='draw', every=0.0))
    assert sorted(results) == [0, 1, 2]
    err = capsys.readouterr().err
    assert '\r' not in err
    lines = err.splitlines()
    assert lines[0].startswith('[draws] 1/3 draws (33 %), ')
    assert lines[-1].startswith('[draws] 3/3 draws (100 %), ') and lines[-1].endswith(' done')


def test_a_failed_sweep_ends_without_a_done_line(capsys, monkeypatch):
    monkeypatch.delenv('FDA_PROGRESS', raising=False)
    with pytest.raises(ZeroDivisionError):
        run_tasks(divide, [(1.0, 1.0), (1.0, 0.0)], jobs=1, desc='div')
    assert 'done' not in capsys.readouterr().err


@pytest.mark.parametrize('text', ['tcp://127.0.0.1:8786', 'tls://scheduler.lan:8786', 'local'])
def test_cluster_addresses(text):
    assert cluster_address(text) == text


@pytest.mark.parametrize('text', ['', 'localhost', '127.0.0.1:8786', 'tcp://127.0.0.1',
                                  'tcp://:8786', 'tcp://host:port'])
def test_a_bad_cluster_address_is_one_error_naming_the_option(text, capsys):
    with pytest.raises(CampaignError, match='^--cluster'):
        cluster_address(text)
    parser = argparse.ArgumentParser(prog='x')
    add_cluster_argument(parser)
    with pytest.raises(SystemExit):
        parser.parse_args(['--cluster', text])
    assert 'argument --cluster: expected' in capsys.readouterr().err


def test_no_scheduler_at_the_address_is_a_campaign_error(monkeypatch):
    monkeypatch.setattr('fda_experiments.campaign.CONNECT_TIMEOUT_S', 1.0)
    with pytest.raises(CampaignError, match='tcp://127.0.0.1:9'):
        with Campaign(jobs=1, cluster='tcp://127.0.0.1:9'):
            pass
