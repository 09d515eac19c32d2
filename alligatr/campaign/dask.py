"""A campaign's runs on a Dask distributed cluster (``simulate --executor dask://HOST:PORT``).

Each run is one Dask task: the mission's text goes with it (a worker on another machine has
no copy of the file) and each worker loads a mission once. The runs are the runs local
processes fly, seed for seed: the same outcome whichever executor flew it. A worker that
dies is Dask's to replace; a run that keeps killing its workers (Dask's ``KilledWorker``)
is recorded as crashed. Needs ``pip install 'alligatr[dask]'``.
"""

from __future__ import annotations

import hashlib
import uuid
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from alligatr.campaign.outcome import Outcome
from alligatr.errors import AlligatrError

__all__ = ["CampaignError", "fly_on_dask"]

_MISSIONS: dict[str, Any] = {}  # a worker's missions, by the hash of their text


class CampaignError(AlligatrError):
    """The campaign cannot fly: its executor is unreachable or missing."""


def _fly_text(text: str, name: str, index: int, seed: int,
              params: Mapping[str, Any]) -> Outcome:
    """On a worker: the mission from its text (loaded once), then the run."""
    from alligatr.campaign.campaign import mission_for
    from alligatr.campaign.outcome import fly

    key = hashlib.sha256(text.encode()).hexdigest()
    mission = _MISSIONS.get(key)
    if mission is None:
        from alligatr.validation import validate_text

        result = validate_text(text, name)
        if result.mission is None:
            return Outcome(index, seed, False, False, "crashed",
                           f"the mission does not load on the worker: "
                           f"{result.errors[0].message if result.errors else '?'}", None,
                           float("nan"), params=dict(params))
        mission = _MISSIONS[key] = result.mission
    return fly(mission_for(mission, params), index, seed, params)


def fly_on_dask(address: str, mission_path: Path, tasks: list[tuple[int, int, Any]],
                done: dict[int, Outcome], progress: Callable[[Outcome], None] | None) -> int:
    """Fly ``tasks`` on the scheduler at ``address`` into ``done``; the workers it had.

    Raises:
        CampaignError: Dask is not installed, or the scheduler does not answer.
        KeyboardInterrupt: Ctrl-C; the runs not flown are cancelled first.
    """
    try:
        from distributed import Client, as_completed
        from distributed.client import FutureCancelledError
        from distributed.scheduler import KilledWorker
    except ImportError:
        raise CampaignError("--executor dask:// needs Dask: pip install 'alligatr[dask]'"
                            ) from None
    text = mission_path.read_text(encoding="utf-8")
    try:
        client = Client(address if "://" in address else f"tcp://{address}", timeout=10)
    except (OSError, TimeoutError) as exc:
        raise CampaignError(f"no Dask scheduler answers at {address}: {exc}") from None
    try:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        campaign = uuid.uuid4().hex  # keys of its own: another campaign's are not its runs
        futures = {client.submit(_fly_text, text, str(mission_path), index, seed, params,
                                 pure=False, key=f"alligatr-{campaign}-{index}-{seed}"):
                   (index, seed, params) for index, seed, params in tasks}
        try:
            for future in as_completed(futures):
                index, seed, params = futures[future]
                try:
                    outcome = future.result()
                except (KilledWorker, FutureCancelledError) as exc:
                    outcome = Outcome(index, seed, False, False, "crashed",
                                      f"the Dask worker flying it died ({type(exc).__name__})",
                                      None, float("nan"), params=dict(params))
                except Exception as exc:  # (a worker without alligatr, ...): this run's, alone
                    outcome = Outcome(index, seed, False, False, "crashed",
                                      f"on the Dask worker: {type(exc).__name__}: {exc}",
                                      None, float("nan"), params=dict(params))
                done[index] = outcome
                if progress is not None:
                    progress(outcome)
        except KeyboardInterrupt:
            client.cancel(list(futures))
            raise
    finally:
        client.close()
    return workers
