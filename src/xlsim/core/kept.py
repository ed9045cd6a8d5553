"""Values kept for objects that cannot change, found again by the objects' identity.

The rule, stated once (every "kept" cache of xlsim follows it, through :class:`KeptByIdentity`
or inlined by hand where a method call would slow a hot path; such a copy says so):

- **Identity, not equality.** A value is found again only for the very same objects
  (``is``), never for equal ones: comparing arrays would cost what keeping saves. The
  objects are held with the value, so they stay alive while kept, and an id that Python
  reuses for a new object after the old one died is a miss, not a stale hit.
- **Only for inputs that cannot change.** The caller keeps a value only when the objects it
  was derived from cannot change afterwards: a read-only array and every array it views
  (:func:`xlsim.physics.maps.unchangeable`), a frozen record (:class:`~xlsim.core.params.Parameters`).
  A value of a writable input is computed, returned and forgotten.
- **Bounded.** At most ``most`` values are held; keeping one more when full first forgets
  them all (a calibration fit or a batch makes new inputs at every step).

A store keeps values for one or two objects (:meth:`KeptByIdentity.get`,
:meth:`KeptByIdentity.get2`: plain methods of fixed arity, so that a lookup costs about what the
hand-written dict lookup did; a numpy single run makes 18) or for a tuple of any length
(:meth:`KeptByIdentity.get_tuple`, slower: for lookups off the hot paths).
"""

from __future__ import annotations

from operator import is_

__all__ = ["KeptByIdentity", "MISSING"]

MISSING = object()  # what a lookup returns for objects with nothing kept


class KeptByIdentity:
    """A bounded store of values kept for objects that cannot change (the rule: this module).

    ``get(obj)`` / ``get2(a, b)`` / ``get_tuple(objects)`` return the value kept for these very
    objects, or :data:`MISSING`; ``keep(value, obj)`` / ``keep2(value, a, b)`` /
    ``keep_tuple(value, objects)`` keep it (the caller has decided that the objects cannot
    change) and return it. ``most``: the most values held (of every arity together)."""

    __slots__ = ("_kept", "most")

    def __init__(self, most: int):
        if most < 1:
            raise ValueError(f"KeptByIdentity: most must be at least 1 (got {most!r})")
        self._kept: dict = {}
        self.most = most

    def get(self, obj):
        """The value kept for this very object (``is``), or :data:`MISSING`."""
        hit = self._kept.get(id(obj))
        if hit is not None and hit[0] is obj:
            return hit[1]
        return MISSING

    def get2(self, a, b):
        """The value kept for these very two objects, in this order, or :data:`MISSING`."""
        hit = self._kept.get((id(a), id(b)))
        if hit is not None and hit[0] is a and hit[1] is b:
            return hit[2]
        return MISSING

    def keep(self, value, obj):
        """Keep ``value`` for ``obj`` (which must not change); returns ``value``. When ``most``
        values are held already, all are forgotten first."""
        kept = self._kept
        if len(kept) >= self.most:
            kept.clear()
        kept[id(obj)] = (obj, value)
        return value

    def keep2(self, value, a, b):
        """Keep ``value`` for the objects ``a`` and ``b`` (neither may change); as :meth:`keep`."""
        kept = self._kept
        if len(kept) >= self.most:
            kept.clear()
        kept[(id(a), id(b))] = (a, b, value)
        return value

    def get_tuple(self, objects: tuple):
        """The value kept for these very objects (a tuple, each compared with ``is``), or
        :data:`MISSING`."""
        hit = self._kept.get((None, *map(id, objects)))
        if hit is not None and all(map(is_, hit[0], objects)):
            return hit[1]
        return MISSING

    def keep_tuple(self, value, objects: tuple):
        """Keep ``value`` for the tuple ``objects`` (none may change); as :meth:`keep`."""
        kept = self._kept
        if len(kept) >= self.most:
            kept.clear()
        kept[(None, *map(id, objects))] = (objects, value)
        return value

    def clear(self) -> None:
        """Forget every value."""
        self._kept.clear()

    def __len__(self) -> int:
        return len(self._kept)
