"""CSV export of the DOF curves of a recording.

Columns: ``time_s`` (seconds since the first posture), ``t_ns`` (the posture clock),
then one column per ``<actor>.<dof>`` in degrees, actors in the order they appear.
Without ``fps``, one row per distinct posture time over all actors; with ``fps``, one
row per frame (clients/timeline.py). Each actor's cells hold its latest posture at the
row's time (sample and hold), empty before its first posture.
"""

from __future__ import annotations

import csv
import io

import numpy as np

from prehension.clients.timeline import Timeline, frame_times

__all__ = ["csv_text"]


def csv_text(timeline: Timeline, actors: list[str] | None = None, *, fps: float | None = None) -> tuple[str, dict]:
    """The CSV document and a summary ``{rows, columns, actors}``. ExportError for an
    unknown actor or a recording without postures."""
    names = timeline.check_actors(actors)
    if fps is None:
        times = np.unique(np.array([p.t_ns for a in names for p in timeline.postures[a]], np.int64))
    else:
        times = frame_times(timeline, fps)
    t0 = int(times[0])
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    header = ["time_s", "t_ns"]
    for a in names:
        header += [f"{a}.{d}" for d in timeline.model_at(a, t0).dof_names]
    writer.writerow(header)
    for t in times:
        row: list[str] = [f"{(int(t) - t0) / 1e9:.6f}", str(int(t))]
        for a in names:
            p = timeline.posture_at(a, int(t))
            n = len(timeline.model_at(a, t0).dof_names)
            row += [""] * n if p is None or len(p.dofs) != n else [f"{v:.4f}" for v in p.dofs]
        writer.writerow(row)
    return out.getvalue(), {"rows": int(len(times)), "columns": len(header), "actors": names}
