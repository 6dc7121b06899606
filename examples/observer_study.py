"""Compare the paper's ESO gains with bandwidth-parameterised ones (poles, bandwidth, noise).

Run ``python examples/observer_study.py OUT_DIR``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from dmeda_ctrl.analysis.observer import analyse_observer
from dmeda_ctrl.config import ESOGains
from dmeda_ctrl.io import atomic_write_text, dumps_json

__all__ = ["main"]


def main(out_dir: str | Path, show: bool = False) -> dict[str, Any]:
    """Analyse the paper's gains and ω_o = 10, 20, 40, 80 rad/s; write ``observer.json``.

    Parameters
    ----------
    out_dir : path-like
        Folder for ``observer.json``.
    show : bool
        Print the poles and bandwidths.

    Returns
    -------
    dict
        Gain-set name -> :meth:`ObserverAnalysis.to_dict`.
    """
    choices = {"paper": ESOGains.paper()}
    choices.update({f"omega_o={w:g}": ESOGains.from_bandwidth(w) for w in (10.0, 20.0, 40.0, 80.0)})
    rows = {name: analyse_observer(gains).to_dict() for name, gains in choices.items()}
    atomic_write_text(Path(out_dir) / "observer.json", dumps_json(rows, indent=2))
    if show:  # pragma: no cover
        for name, row in rows.items():
            print(name, row["poles"], row["disturbance_bandwidth_rad_s"])
    return rows


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1] if len(sys.argv) > 1 else "example-out", show=True)
