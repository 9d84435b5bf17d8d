from __future__ import annotations

import pytest

from tests.faults.rig import write_results


@pytest.fixture(scope="session", autouse=True)
def _fault_report():
    yield
    write_results()
