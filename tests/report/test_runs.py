"""MLflow links and histories, with a stand-in client (no tracking store needed)."""

from __future__ import annotations

from types import SimpleNamespace

from mowm.report.runs import loss_history, open_client, run_ref, run_url


class FakeClient:
    def get_run(self, run_id: str) -> SimpleNamespace:
        if run_id != "r1":
            raise KeyError(run_id)
        return SimpleNamespace(info=SimpleNamespace(experiment_id="7"))

    def get_metric_history(self, run_id: str, key: str) -> list[SimpleNamespace]:
        return [SimpleNamespace(step=10, value=0.5), SimpleNamespace(step=0, value=1.0)]


def test_links() -> None:
    assert run_url("http://mlflow:5000", "r", "3") == "http://mlflow:5000/#/experiments/3/runs/r"
    ref = run_ref(FakeClient(), "sqlite:///x.db", "r1")
    assert ref.url == "http://127.0.0.1:5000/#/experiments/7/runs/r1"
    assert run_ref(FakeClient(), "sqlite:///x.db", "other").experiment_id is None
    assert run_ref(None, "sqlite:///x.db", "r1").url.endswith("#/runs/r1")


def test_history(tmp_path) -> None:  # noqa: ANN001
    assert loss_history(FakeClient(), "r1") == [(0, 1.0), (10, 0.5)]
    assert loss_history(None, "r1") == []
    assert open_client(f"sqlite:///{tmp_path / 'absent.db'}") is None
    assert not (tmp_path / "absent.db").exists()


def test_display_uri_names_no_machine_path(tmp_path) -> None:  # noqa: ANN001
    from mowm.report.runs import display_uri

    db = tmp_path / "mlflow.db"
    assert display_uri(f"sqlite:///{db}", root=tmp_path) == "sqlite:///mlflow.db"
    outside = f"sqlite:///{tmp_path.parent / 'elsewhere.db'}"
    assert display_uri(outside, root=tmp_path) == outside  # not ours to shorten
    assert display_uri("http://mlflow:5000") == "http://mlflow:5000"
