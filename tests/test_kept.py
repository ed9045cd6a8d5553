"""xlsim.core.kept.KeptByIdentity: the rule of every kept cache (identity, not equality; only
what the caller keeps; bounded, forgotten all at once when full)."""

import numpy as np
import pytest

from xlsim.core.kept import MISSING, KeptByIdentity
from xlsim.physics.maps import unchangeable


def test_found_again_for_the_same_object_only_not_an_equal_one():
    kept = KeptByIdentity(8)
    a = np.arange(3.0)
    a.flags.writeable = False
    equal = a.copy()
    equal.flags.writeable = False
    assert kept.keep("value of a", a) == "value of a"
    assert kept.get(a) == "value of a"
    assert np.array_equal(equal, a) and kept.get(equal) is MISSING
    assert kept.get(a.view()) is MISSING  # a view of it is another object


def test_two_objects_are_matched_in_order_and_both_by_identity():
    kept = KeptByIdentity(8)
    a, b = object(), object()
    kept.keep2(42, a, b)
    assert kept.get2(a, b) == 42
    assert kept.get2(b, a) is MISSING
    assert kept.get2(a, object()) is MISSING
    assert kept.get(a) is MISSING  # one object is not the pair


def test_a_tuple_of_objects_is_matched_element_by_element_by_identity():
    kept = KeptByIdentity(8)
    a, b, c = object(), object(), object()
    kept.keep_tuple("abc", (a, b, c))
    kept.keep2("ab", a, b)
    assert kept.get_tuple((a, b, c)) == "abc"
    assert kept.get_tuple((a, c, b)) is MISSING and kept.get_tuple((a, b)) is MISSING
    assert kept.get_tuple((a, b, object())) is MISSING
    kept.keep_tuple("pair", (a, b))  # a pair by tuple and by get2: two entries, not one
    assert kept.get2(a, b) == "ab" and kept.get_tuple((a, b)) == "pair"
    x = np.zeros(2)
    x.flags.writeable = False
    assert kept.get_tuple((x.view(), b, c)) is MISSING  # an equal object is not it


def test_none_and_falsy_values_are_kept_values_not_misses():
    kept = KeptByIdentity(8)
    a, b = object(), object()
    kept.keep(None, a)
    kept.keep2(0.0, a, b)
    assert kept.get(a) is None
    assert kept.get2(a, b) == 0.0


class _Thing:
    pass


def test_a_dead_objects_reused_id_is_a_miss():
    """The store holds its objects with their values (kept alive: their ids cannot be reused
    while kept); an entry under an id that a dead object had and a new object now has (what a
    cache holding only ids would find) is a miss for the new object, not a stale hit."""
    kept = KeptByIdentity(8)
    old = _Thing()
    kept.keep("old", old)
    assert kept._kept[id(old)][0] is old
    new = _Thing()
    kept._kept[id(new)] = (_Thing(), "the dead object's value")  # as if its id were reused
    assert kept.get(new) is MISSING
    kept._kept[(id(new), id(old))] = (_Thing(), old, "the dead object's value")
    assert kept.get2(new, old) is MISSING
    kept._kept[(None, id(old), id(new))] = ((old, _Thing()), "the dead object's value")
    assert kept.get_tuple((old, new)) is MISSING
    kept.keep("new", new)  # a new value replaces the stale entry
    assert kept.get(new) == "new" and kept.get(old) == "old"


def test_only_what_the_caller_keeps_is_kept():
    """The store keeps nothing by itself: a caller asks unchangeable() (or Parameters) first."""
    kept = KeptByIdentity(8)
    writable = np.arange(3.0)
    view = writable.view()
    view.flags.writeable = False  # read-only, but the array it views can change
    frozen = np.arange(3.0)
    frozen.flags.writeable = False
    for a in (writable, view, frozen):
        if kept.get(a) is MISSING and unchangeable(a):
            kept.keep(float(a.sum()), a)
    assert kept.get(writable) is MISSING and kept.get(view) is MISSING
    assert kept.get(frozen) == 3.0 and len(kept) == 1


def test_bounded_forgets_all_when_full():
    kept = KeptByIdentity(3)
    objs = [object() for _ in range(4)]
    for i, o in enumerate(objs[:3]):
        kept.keep(i, o)
    assert len(kept) == 3 and [kept.get(o) for o in objs[:3]] == [0, 1, 2]
    kept.keep(3, objs[3])  # full: all forgotten first, then this one kept
    assert len(kept) == 1
    assert [kept.get(o) for o in objs[:3]] == [MISSING] * 3 and kept.get(objs[3]) == 3
    pairs = KeptByIdentity(2)
    pairs.keep2("ab", objs[0], objs[1])
    pairs.keep2("ba", objs[1], objs[0])
    pairs.keep2("ac", objs[0], objs[2])
    assert len(pairs) == 1 and pairs.get2(objs[0], objs[1]) is MISSING
    pairs.keep_tuple("abc", tuple(objs[:3]))  # every arity counts toward the bound
    pairs.keep_tuple("bcd", tuple(objs[1:]))
    assert len(pairs) == 1 and pairs.get2(objs[0], objs[2]) is MISSING
    assert pairs.get_tuple(tuple(objs[1:])) == "bcd"
    pairs.clear()
    assert len(pairs) == 0 and pairs.get_tuple(tuple(objs[1:])) is MISSING


def test_a_bound_below_one_is_refused():
    with pytest.raises(ValueError, match="most must be at least 1"):
        KeptByIdentity(0)


def _writable_copy(data):
    """The vehicle's tables with every array a writable copy (as a user builds them)."""
    from dataclasses import replace

    def copies(record):
        return replace(record, **{f: np.array(getattr(record, f)) for f in
                                  ("torque_Nm", "speed_rpm", "efficiency",
                                   "max_torque_speed_rpm", "max_torque_Nm", "power_W", "soc",
                                   "voltage_drop_V") if hasattr(record, f)})

    return type(data)(copies(data.motor), copies(data.generator), copies(data.battery))


@pytest.mark.parametrize("compiled", [False, True])
def test_tables_changed_in_place_are_not_served_from_a_kept_value(compiled):
    """A map or battery table whose arrays can change is never kept: edited in place between
    two runs, the second run gives what a new table with the edited values gives (on the numpy
    and the compiled path: the kept axes, stacked maps and loop tables of physics/maps.py and
    runs/fused.py)."""
    from xlsim.core.cycles import load_cycle
    from xlsim.core.params import Parameters
    from xlsim.runs import jit
    from xlsim.runs.simulate import default_data, simulate

    if compiled and not jit.available():
        pytest.skip("numba is not installed: the compiled path is not tested")
    p, cycle = Parameters(), load_cycle("udds")
    data = _writable_copy(default_data())
    was = jit.enabled()
    jit.enable(compiled)
    try:
        first = simulate(p, cycle, data).summary
        before = first["ED_el_kWh_per_100km"]
        data.motor.max_torque_Nm[...] *= 0.8  # the 0-60 run's curve (kept per map elsewhere)
        data.motor.efficiency[...] *= 0.9
        data.generator.efficiency[...] *= 0.9
        data.battery.voltage_drop_V[...] *= 2.0
        data.motor.speed_rpm[1:] *= 1.05  # an axis too (still increasing)
        second = simulate(p, cycle, data).summary
        new = simulate(p, cycle, _writable_copy(data)).summary
    finally:
        jit.enable(was)
    after, fresh = second["ED_el_kWh_per_100km"], new["ED_el_kWh_per_100km"]
    assert after == fresh
    assert second["t_0_60_s"] == new["t_0_60_s"] > first["t_0_60_s"]
    assert after > before * 1.05  # the edit matters (10 % lower efficiencies, doubled drops)
