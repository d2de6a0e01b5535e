"""Tracking metrics of a collaborative run, as the paper tabulates them (Tables 3-4)."""
from __future__ import annotations


def metrics(rows: list, n: int, dt: float) -> dict:
    """IAE, ITAE, ISE of the X and Y tracking errors per vehicle, in cm (as in the paper), and of
    the synchronisation errors e_si = e_i - mean(e) (Eq. 11)."""
    out = {}
    for i in range(n):
        for k, ax in ((0, "X"), (1, "Y")):
            e = [(r["p_d"][i][k] - r["p"][i][k]) * 100 for r in rows]
            ts = [r["t_s"] for r in rows]
            out[f"{ax}e{i + 1}"] = {"IAE": sum(abs(x) for x in e) * dt, "ITAE": sum(t * abs(x) for t, x in zip(ts, e)) * dt,
                                    "ISE": sum(x * x for x in e) * dt}
            es = [((r["p_d"][i][k] - r["p"][i][k]) - sum(r["p_d"][j][k] - r["p"][j][k] for j in range(n)) / n) * 100
                  for r in rows]
            out[f"{ax}s{i + 1}"] = {"IAE": sum(abs(x) for x in es) * dt, "ITAE": sum(t * abs(x) for t, x in zip(ts, es)) * dt,
                                    "ISE": sum(x * x for x in es) * dt}
    return out
