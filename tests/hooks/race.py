"""``python tests/hooks/race.py URL STUDY ACTION FOLDER``: one racer of a test's race.

It imports, opens the storage and loads the study (the slow part), prints ``ready``, then
waits for one line on stdin: the test's start signal, written to every racer once all are
ready, so they act at the same instant without any sleep. It then does ACTION on the study
and prints its outcome as one JSON line.

ACTION: ``take`` (try the shared agent's lock: ``{"mine": bool}``) or ``recover`` (what
every ``linkadapt run`` does first: ``{}``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import optuna

from linkadapt.study.storage import open_storage

url, name, action, folder = sys.argv[1:5]
study = optuna.load_study(study_name=name, storage=open_storage(url))
study.get_trials(deepcopy=False)  # connected, and the trials cached, before the start
if action == "take":
    from linkadapt.study.agents._lock import Lease

    lease = Lease(study, Path(folder), 1, 30)
    print("ready", flush=True)
    sys.stdin.readline()
    print(json.dumps({"mine": lease.take() is None}), flush=True)
elif action == "recover":
    from linkadapt.study.run._recovery import recover

    print("ready", flush=True)
    sys.stdin.readline()
    recover(study, Path(folder), grace_period=3600)
    print(json.dumps({}), flush=True)
else:
    raise SystemExit(f"unknown action {action!r}")
