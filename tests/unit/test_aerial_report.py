"""The aerial experiment's Markdown: a diverged run is named above its table, whichever of the
two configurations it is, and the table's rows stay one contiguous Markdown table."""
from rig.aerial_experiment import AXES, markdown


def _config(label, diverged):
    row = {"IAE": 1.0, "ITAE": 2.0, "ISE": 3.0}
    return {"label": label, "diverged": diverged, "max_abs_error_cm": 120.0 if diverged else 5.0, "seeds": [7, 8],
            **{k: dict(row) for k in AXES}}


def test_a_diverged_second_configuration_does_not_break_the_table():
    change = {k: {"IAE": -0.5, "ITAE": -0.5, "ISE": -0.5} for k in AXES}
    summary = {"exp1": {"configurations": [_config("TDE-PID", True), _config("NTSM", True)],
                        "change_second_vs_first": change,
                        "change_per_seed": {k: {m: [-0.4, -0.6] for m in v} for k, v in change.items()}}}
    lines = markdown(summary, 1.0).splitlines()
    head = lines.index("| configuration | axis | IAE | ITAE | ISE |")
    rows = lines[head + 2:head + 2 + 2 * len(AXES)]
    assert all(r.startswith("| TDE-PID |") or r.startswith("| NTSM |") for r in rows), rows
    notes = [i for i, ln in enumerate(lines) if "diverged**" in ln]
    assert len(notes) == 2 and all(i < head for i in notes)
    # the change table: the mean, and the range seed by seed in brackets
    assert "| Xe1 | -50.0 % [-60 … -40] | -50.0 % [-60 … -40] | -50.0 % [-60 … -40] |" in lines
    assert any("Mean over 2 simulator seeds (7, 8)" in ln for ln in lines)
