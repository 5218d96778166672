"""A subset of a study's jobs: ``--design``, ``--scenario`` and ``--stage`` globs of
`workbench run` and `workbench report` (shell-style patterns: ``C*``, ``push_?``, ``dart``).

`select_study` keeps the designs, stages and scenarios that match (a glob that matches nothing
is a `SpecError` listing the names there are); `SelectedStore` shows a report the rows of the
selected jobs only.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, replace

from workbench.config.keys import suggest
from workbench.errors import SpecError


@dataclass(frozen=True)
class Selection:
    """Globs of design, scenario and stage names; an empty tuple keeps every name."""

    designs: tuple[str, ...] = ()
    scenarios: tuple[str, ...] = ()
    stages: tuple[str, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.designs or self.scenarios or self.stages)

    def keeps(self, design: str, stage: str, scenario: str) -> bool:
        return all(not globs or any(fnmatch.fnmatchcase(name, g) for g in globs)
                   for name, globs in ((design, self.designs), (stage, self.stages),
                                       (scenario, self.scenarios)))

    def check(self, source: str, names: dict[str, list[str]]) -> None:
        """Refuse a glob matching none of `names` (``{"design": [...], ...}``)."""
        for what, globs in (("design", self.designs), ("scenario", self.scenarios),
                            ("stage", self.stages)):
            known = list(dict.fromkeys(names[what]))
            for g in globs:
                if not any(fnmatch.fnmatchcase(n, g) for n in known):
                    shown = ", ".join(known[:20]) + (", ..." if len(known) > 20 else "")
                    raise SpecError(source, f"--{what}", f"a name or glob matching a {what} "
                                    f"of the study ({shown})" + suggest(g, known), g)


def select_study(study, sel: Selection):
    """The study with only the selected designs, stages and scenarios (the study itself when
    nothing is selected); SpecError for a glob that matches nothing or an empty selection."""
    if not sel:
        return study
    sel.check(study.path, {"design": [d.name for d in study.designs],
                           "scenario": [s.name for s in study.scenarios],
                           "stage": [st.name for st in study.stages]})
    designs = tuple(d for d in study.designs
                    if not sel.designs or any(fnmatch.fnmatchcase(d.name, g)
                                              for g in sel.designs))
    stages = []
    for st in study.stages:
        if sel.stages and not any(fnmatch.fnmatchcase(st.name, g) for g in sel.stages):
            continue
        kept = tuple(s for s in st.scenarios if not sel.scenarios
                     or any(fnmatch.fnmatchcase(s, g) for g in sel.scenarios))
        if kept and any(st.runs(d.name) for d in designs):
            stages.append(replace(st, scenarios=kept))
    if not designs or not stages:
        raise SpecError(study.path, "--design/--scenario/--stage", "a selection that keeps "
                        "at least one job (no stage runs the selected scenarios)")
    used = {s for st in stages for s in st.scenarios}
    return replace(study, designs=designs, stages=tuple(stages),
                   scenarios=tuple(s for s in study.scenarios if s.name in used))


class SelectedStore:
    """A read view of a `Store` for the report: the latest run's job list and the rows cut
    to the selected jobs (a glob matching none of the stored names is a SpecError)."""

    def __init__(self, store, sel: Selection):
        self._store, self._sel = store, sel
        jobs = store.get_meta("jobs")
        rows = store.rows([tuple(j[:3]) for j in jobs]) if jobs else store.rows()
        sel.check(str(store.out_dir), {"design": [r.design for r in rows],
                                       "scenario": [r.scenario for r in rows],
                                       "stage": [r.stage for r in rows]})
        self._keys = {r.key for r in rows if sel.keeps(r.design, r.stage, r.scenario)}
        self._jobs = [j for j in jobs if tuple(j[:3]) in self._keys] if jobs else None

    def get_meta(self, key: str):
        return self._jobs if key == "jobs" else self._store.get_meta(key)

    def rows(self, keys=None):
        return [r for r in self._store.rows(keys) if r.key in self._keys]

    def __getattr__(self, name):
        return getattr(self._store, name)
