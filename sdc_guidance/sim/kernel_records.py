"""Named parameter records of the compiled Monte Carlo kernels.

The kernels (:mod:`sdc_guidance.sim.tracking_kernel`, :mod:`sdc_guidance.sim.wind_kernel`)
take their parameters as a few records, one per kind of thing (the time grid, the vehicle, the
law and its table, the target, the observation, the runs' arrays), and read every field by
name.  A record is a :class:`typing.NamedTuple`, which numba passes into compiled code as a
struct with attribute access (one compiled kernel per record type signature, cached on disk
like any other argument types).  :func:`keyword_only` makes a record constructible by keyword
only, so that no field is filled by position anywhere: a swapped argument is either a visibly
wrong ``name=value`` or a record of the wrong type, which fails to compile.

Importing this module does not import numba.
"""
from __future__ import annotations

import typing


def keyword_only(record):
    """``record`` (a :class:`typing.NamedTuple` class) that takes its fields by keyword only.

    Returns a subclass of the same name, fields and docstring whose constructor refuses
    positional values (TypeError) and converts every field annotated ``int``, ``float`` or
    ``bool`` to that type: numba then sees one type signature whatever Python or NumPy scalars
    the caller passes (an int time step would otherwise compile integer arithmetic, and a
    kernel of its own).  numba types the record as the NamedTuple it is (its ``_fields`` are
    the base's); it pickles and copies by keyword.  Built in Python, passed into compiled
    code: compiled code cannot construct it (numba binds a class's arguments by position).
    """
    scalars = {name: kind for name, kind in typing.get_type_hints(record).items()
               if kind in (int, float, bool)}

    def __new__(cls, *values, **fields):
        if values:
            raise TypeError(f'{cls.__name__} takes its fields by keyword only '
                            f'({", ".join(cls._fields)}), got {len(values)} by position')
        for name, kind in scalars.items():
            if name in fields:
                fields[name] = kind(fields[name])
        return record.__new__(cls, **fields)

    def __getnewargs_ex__(self):
        return (), self._asdict()

    return type(record.__name__, (record,), {
        '__slots__': (), '__new__': __new__, '__getnewargs_ex__': __getnewargs_ex__,
        '__module__': record.__module__, '__qualname__': record.__qualname__,
        '__doc__': record.__doc__})
