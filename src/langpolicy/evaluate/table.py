"""The metrics printed as the paper's Table 1 row, then the rates with their 95% CIs."""

from __future__ import annotations

from typing import Any


def _num(value: float | None, fmt: str = ".3f") -> str:
    return "-" if value is None else format(value, fmt)


def print_table(m: dict[str, Any]) -> None:
    """The paper's Table 1 row (Pick Pour Seq Dtc PIn QDif MAE Dst, pour success by feature
    set), then the rates with their 95% CIs."""
    cols = ["Pick", "Pour", "Seq", "Dtc", "PIn", "QDif", "MAE", "Dst"]
    cols += [("None" if f == "none" else f) for f in m["by_features"]]
    values = [
        _num(m["pick"]["rate"], ".2f"),
        _num(m["pour"]["rate"], ".2f"),
        _num(m["seq"]["rate"], ".2f"),
        f"{_num(m['dtc']['pick'], '.2f')}/{_num(m['dtc']['pour'], '.2f')}",
        _num(m["pin"]["mean"], ".2f"),
        _num(m["qdif"]["rate"], ".2f"),
        f"{_num(m['mae']['pick'], '.2f')}/{_num(m['mae']['pour'], '.2f')}",
        f"{_num(m['dst']['pick'], '.1f')}/{_num(m['dst']['pour'], '.1f')}",
    ]
    values += [_num(v["rate"], ".2f") for v in m["by_features"].values()]
    widths = [max(len(c), len(v)) + 1 for c, v in zip(cols, values, strict=True)]
    print("".join(c.rjust(w) for c, w in zip(cols, widths, strict=True)))
    print("".join(v.rjust(w) for v, w in zip(values, widths, strict=True)))
    print("(Dtc, MAE in rad, Dst in cm: pick/pour; feature-set columns: pour success)")
    print(f"\n{'metric':<22}{'rate':>7}  {'95% CI':<15}{'n':>5}")
    for key in ("pick", "pour", "seq", "pour_given_pick", "qdif"):
        r = m[key]
        print(f"{key:<22}{r['rate']:>7.3f}  [{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]   {r['n']:>5}")
    for key, label in (("dtc", "dtc"), ("attention_accuracy", "attention acc.")):
        print(f"{label:<22}pick {_num(m[key]['pick'])}  pour {_num(m[key]['pour'])}")
    for key, label in (("mae", "mae (rad)"), ("dst", "dst (cm)")):
        n = m[key]["n"]
        print(
            f"{label:<22}pick {_num(m[key]['pick'])} (n {n['pick']})  "
            f"pour {_num(m[key]['pour'])} (n {n['pour']})"
        )
    print(f"{'pin':<22}{_num(m['pin']['mean'])} (n {m['pin']['n']})")
    by = ", ".join(
        f"{k} {_num(v['rate'], '.2f')} (n {v['n']})" for k, v in m["by_features"].items()
    )
    print(f"{'pour by feature set':<22}{by}")
    print(
        f"skipped seeds {m.get('n_skipped', 0)}, blow-ups {m['n_blowup']}, "
        f"time-outs {m['n_timeout']}"
    )
