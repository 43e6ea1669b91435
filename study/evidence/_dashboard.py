"""``linkadapt dashboard``: optuna-dashboard over a linkadapt storage, feasibility included.

Two things make optuna-dashboard 0.21 show a constrained study rightly:

- every trial also stores its constraint under Optuna's legacy list attribute, which the
  dashboard reads (``_storage.store_legacy_constraints``): plots then mark infeasible trials;
- its server picks "best trials" as the Pareto front of *all* complete trials, constraints
  ignored, so infeasible trials get the badge. This command's server takes the front of the
  feasible trials only, as ``Study.best_trials`` does. There is no public hook for it: the one
  function ``_feasible_best_trials`` wraps the dashboard's module-level front function, checked
  against optuna-dashboard 0.21.0, in the process that serves the dashboard only (never at
  import).

Trial artifacts registered with Optuna's artifact API (``RESULTS/.artifacts``) appear in the
dashboard's Artifacts tab.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from linkadapt.study.artifacts import artifact_store
from linkadapt.study.core import LinkadaptError
from linkadapt.study.storage import is_feasible, open_storage


def _require() -> Any:
    try:
        import optuna_dashboard
    except ImportError:
        raise LinkadaptError("the dashboard needs optuna-dashboard: "
                             "pip install 'optuna-dashboard>=0.21,<0.22'") from None
    return optuna_dashboard


def feasible_front(front: Callable[..., list]) -> Callable[..., list]:
    """``front(trials, directions)`` restricted to feasible trials when any has constraints."""

    def wrapped(trials: Sequence[Any], directions: Sequence[Any]) -> list:
        if any(t.constraints for t in trials):
            trials = [t for t in trials if is_feasible(t.constraints)]
        return front(list(trials), directions)

    wrapped.__wrapped__ = front  # type: ignore[attr-defined]
    return wrapped


def _feasible_best_trials() -> None:
    from optuna_dashboard import _app  # private: the only place the front is chosen (0.21.0)

    if not hasattr(_app.get_pareto_front_trials, "__wrapped__"):
        _app.get_pareto_front_trials = feasible_front(_app.get_pareto_front_trials)


def dashboard_app(url: str, results: str | Path = "results") -> Any:
    """The dashboard's WSGI application over the storage ``url`` (not created if missing)."""
    dash = _require()
    storage = open_storage(url, create=False)
    _feasible_best_trials()
    return dash.wsgi(storage, artifact_store=artifact_store(results))


def serve(url: str, results: str | Path, host: str, port: int) -> None:
    """Serve the dashboard until interrupted."""
    from wsgiref.simple_server import make_server

    app = dashboard_app(url, results)
    with make_server(host, port, app) as httpd:
        print(f"optuna-dashboard on http://{host}:{port}/ (Ctrl-C to stop)", flush=True)
        httpd.serve_forever()
