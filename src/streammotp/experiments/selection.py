"""Which runs ``motp-runs`` may rank or average together, and which keys it knows.

A metric key means the same thing only on the same data, split, eval setting and detector: the best
AMOTA of a store can be a Kalman run on another dataset, and a row of ``--group-by eval.max_age`` can
average trackers. ``--best`` refuses candidates from several (dataset, split, setting, detector)
combinations and ``--group-by`` a row mixing (method, dataset, split, setting, detector), naming them,
unless ``--where KEY=VALUE`` (or ``--kind`` / ``--filter``) narrows the runs or ``--all`` asks for it.
Runs that predate these tags read ``-`` and form a combination of their own.
"""

from __future__ import annotations

import difflib
from collections import Counter
from collections.abc import Iterable, Sequence

from streammotp.experiments.history import IDENTITY, RunRecord

RANKED = ("dataset", "split", "setting", "detector")
"""What ``--best`` candidates must share."""
AVERAGED = ("method", *RANKED)
"""What the runs of one ``--group-by`` row must share."""
SCOPE = ("dataset", "split", "setting", "detector", "classes", "tp_recall")
"""What a table's title states about its runs."""


def known_keys(runs: Iterable[RunRecord]) -> set[str]:
    return set().union(*(r.keys() for r in runs))


def known_metrics(runs: Iterable[RunRecord]) -> set[str]:
    return {m for r in runs for m in r.metrics}


def check_keys(keys: Sequence[str], known: set[str], flag: str) -> None:
    """ValueError naming the keys no run has, a close match, and the known ones (a quiet "-" column hides a typo)."""
    unknown = [k for k in keys if k not in known]
    if not unknown or not known:
        return
    listed = [k for k in IDENTITY if k in known]
    listed += sorted(k for k in known if k not in IDENTITY and not k.startswith(("params.", "tags.")))
    hint = difflib.get_close_matches(unknown[0], listed, n=3)
    raise ValueError(f"{flag}: no run here has {', '.join(map(repr, unknown))}"
                     + (f" (did you mean {', '.join(hint)}?)" if hint else "") + f"; known: {', '.join(listed)}")


def parse_where(items: Sequence[str] | None) -> list[tuple[str, str]]:
    out = []
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--where {item!r}: expected KEY=VALUE, e.g. --where dataset=synth --where detector=gt")
        out.append((key.strip(), value.strip()))
    return out


def where(runs: list[RunRecord], conditions: Sequence[tuple[str, str]]) -> list[RunRecord]:
    """The runs whose every ``KEY`` reads ``VALUE`` (a missing key reads ``-``)."""
    return [r for r in runs if all(_read(r, k) == v for k, v in conditions)]


def _read(run: RunRecord, key: str) -> str:
    value = run.value(key)
    return "-" if value is None else str(value)


def combinations(runs: Iterable[RunRecord], keys: Sequence[str]) -> Counter:
    return Counter(tuple(_read(r, k) for k in keys) for r in runs)


def check_one_combination(runs: Sequence[RunRecord], keys: Sequence[str], what: str) -> None:
    """ValueError listing the combinations of ``keys`` when ``runs`` span several."""
    combos = combinations(runs, keys)
    if len(combos) < 2:
        return
    listed = "; ".join(" ".join(f"{k}={v}" for k, v in zip(keys, c)) + f" ({n} run{'s' * (n > 1)})"
                       for c, n in combos.most_common())
    first = combos.most_common(1)[0][0]
    i = next(i for i in range(len(keys)) if len({c[i] for c in combos}) > 1)  # the first key that tells them apart
    raise ValueError(f"{what} spans {len(combos)} ({', '.join(keys)}) combinations: {listed}. Narrow the runs, e.g. "
                     f"--where {keys[i]}={first[i]} (or --kind / --filter), or pass --all to compare them anyway")


def scope(runs: Iterable[RunRecord]) -> dict[str, list[str]]:
    """The distinct values of :data:`SCOPE` over ``runs`` (those every run lacks left out)."""
    runs = list(runs)
    out = {}
    for key in SCOPE:
        values = sorted({_read(r, key) for r in runs})
        if values and values != ["-"]:
            out[key] = values
    return out


def scope_line(runs: Iterable[RunRecord]) -> str:
    """``dataset=synth split=synth_val ... classes=vehicle tp_recall=none`` (several values joined by ``|``), of the
    runs whose values a table shows (finished ones) when there are any: a failed cell scored nothing."""
    runs = list(runs)
    results = [r for r in runs if r.is_result]
    return " ".join(f"{k}={'|'.join(v)}" for k, v in scope(results or runs).items())
