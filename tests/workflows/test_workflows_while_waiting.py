"""run_cases' ``while_waiting``: called once the cases are on a cluster, an error in it logged,
not raised (the pipeline compiles the surrogate's kernels there while the workers compute).
An in-process dask cluster (threads) and a stand-in for the FE case."""
import logging

import pytest

from workflows.runner import CaseStore, run_cases

from test_workflows_integrity import _case, _result

distributed = pytest.importorskip("dask.distributed")


@pytest.fixture
def client():
    cl = distributed.Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None)
    yield cl
    cl.close()


def test_while_waiting_runs_once_after_the_cases_are_submitted(tmp_path, monkeypatch, client):
    import workflows.runner as runner
    monkeypatch.setattr(runner, "execute_case", lambda c: _result())
    calls = []
    store = CaseStore(tmp_path / "run")
    rep = run_cases([_case(), _case("clamp-p0.2")], store, client=client, progress=False,
                    while_waiting=lambda: calls.append(1))
    assert calls == [1]
    assert sorted(rep.computed) == sorted([_case().name, _case("clamp-p0.2").name]) and store.done(_case())


def test_an_error_in_while_waiting_is_logged_and_the_run_goes_on(tmp_path, monkeypatch, client, caplog):
    import workflows.runner as runner
    monkeypatch.setattr(runner, "execute_case", lambda c: _result())
    monkeypatch.setattr(logging.getLogger("workflows"), "propagate", True)
    caplog.set_level(logging.WARNING, logger="workflows")

    def broken():
        raise RuntimeError("no compiler today")
    store = CaseStore(tmp_path / "run")
    run_cases([_case()], store, client=client, progress=False, while_waiting=broken)
    assert store.done(_case())
    assert any("while_waiting failed" in r.getMessage() and "no compiler today" in r.getMessage()
               for r in caplog.records)


def test_a_serial_run_does_not_call_it(tmp_path, monkeypatch):
    import workflows.runner as runner
    monkeypatch.setattr(runner, "execute_case", lambda c: _result())
    run_cases([_case()], CaseStore(tmp_path / "run"), workers=0, progress=False,
              while_waiting=lambda: pytest.fail("called in a serial run"))
