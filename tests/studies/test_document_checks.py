"""Every declared study's checks table, one test id per check, on the session's quick runs.

The table (``STUDY.checks``) is the only home of each document value: a failing check names
its metric, the reproduced value, the document source and the target.
"""

import pytest

from powerassist.core.results import verdict
from powerassist.core.study import Study, checked, describe_check
from powerassist.studies import all_studies

#: The studies declared as a :class:`Study`, with their quick config's checks table.
TABLES = {
    name: mod.STUDY.checks_for(mod.STUDY.make_config(quick=True))
    for name, mod in all_studies().items()
    if isinstance(getattr(mod, "STUDY", None), Study)
}


@pytest.mark.parametrize(
    ("study", "name"),
    [pytest.param(s, k, id=f"{s}:{k}") for s, table in TABLES.items() for k in checked(table)],
)
def test_document_check(quick_runs, study, name):
    check = TABLES[study][name]
    value = quick_runs.results(study).metrics[name]
    assert verdict(value, check) == "pass", describe_check(name, value, check)


@pytest.mark.parametrize("study", TABLES)
def test_results_carry_the_checks_table(quick_runs, study):
    # results.json (what the report reads) holds exactly the study's table, value by value
    assert quick_runs.results(study).checks == TABLES[study]
