"""The generic map (orchestrator.distributed) in this process, and the worker's FMU pool."""

import numpy as np
import pytest

from catenary_fe.errors import PcsimError
from orchestrator.distributed import FmuPool, map_points, map_values


def _square(x):
    if x == 3:
        raise ValueError("three is not allowed")
    return {"x": x, "y": x * x}


def test_map_points_in_process_keeps_order_and_reports_failures():
    seen = []
    res = map_points(_square, [5, 3, 1], workers=0, on_result=lambda r: seen.append(r.index))
    assert seen == [0, 1, 2]
    assert [r.ok for r in res] == [True, False, True]
    assert res[0].value == {"x": 5, "y": 25} and res[2].value["y"] == 1
    assert "ValueError: three is not allowed" in res[1].error and "_square" in res[1].error
    with pytest.raises(PcsimError, match="1 of 3 cases failed: case 2: ValueError"):
        map_values(_square, [5, 3, 1], workers=0, what="case")
    assert map_values(_square, [], workers=0) == []


def _drive(fmu, F0_N, n=400):
    fmu.setup(0.0, F0_N, 0.01)
    out = []
    for k in range(n):
        fmu.set_contact_force(F0_N + 30.0 * np.sin(0.02 * k))
        fmu.do_step(k * 1e-3, 1e-3)
        out.append(fmu.head())
    return np.array(out)


@pytest.mark.parametrize("which", ["pythonfmu", "c3dof"])
def test_pooled_fmu_after_reset_runs_exactly_as_a_fresh_one(which, request, vendor_mapping):
    from orchestrator.fmi.checked import CoSimFMU
    from orchestrator.scenario import FmuMapping

    if which == "pythonfmu":
        from orchestrator.fmi.builtin import ensure_builtin

        path, mapping = ensure_builtin("Pantograph3DOF"), FmuMapping()
        p1, p2 = {"m1": 7.0}, {"m1": 5.0, "c1": 40.0}
    else:
        path, mapping = request.getfixturevalue("c3dof_fmu"), vendor_mapping
        p1, p2 = {"panto.m1": 7.0}, {"panto.m1": 5.0}
    pool = FmuPool()
    a = pool.acquire(path, mapping, p1)
    first = _drive(a, 145.0)
    pool.release(a)
    b = pool.acquire(path, mapping, p2)  # the same instance, reset, new parameters
    assert b is a and pool.reused == 1 and pool.opened == 1
    reused = _drive(b, 160.0)
    pool.release(b)
    with CoSimFMU.open(path, mapping, p2) as fresh:
        assert np.array_equal(reused, _drive(fresh, 160.0))
    assert not np.array_equal(first, reused)
    # an unknown parameter name is checked on reuse too, and the FMU stays in the pool
    with pytest.raises(PcsimError, match="no variable 'nope'"):
        pool.acquire(path, mapping, {"nope": 1.0})
    c = pool.acquire(path, mapping, p1)
    assert c is a
    c.close()  # a closed FMU is not handed out again
    pool.release(c)
    d = pool.acquire(path, mapping, p1)
    assert d is not a and pool.opened == 2
    pool.release(d)
    pool.close_all()
