"""Input checks written once: per-joint vectors, numbers with their unit, table keys, run sizes.

Every caller keeps its own error class and the prefix that says where the value came from
(``"exp.toml: [initial] q0"``, ``"gain kp"``, ...); the wording after it is the same everywhere.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np

from .errors import InputError, closest

#: What raises a problem: an error class called with the whole message, or a function called
#: with (problem, joint) that builds its own message (``joint`` None: the whole vector).
ErrorFactory = Callable[..., Exception]

_REAL_KINDS = "iuf"  # numpy dtype kinds of numbers: signed, unsigned, floating (not bool)


def _is_number(x: object) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(
        x, (bool, np.bool_)
    )


def _not_numbers(value: object) -> str | None:
    """None when ``value`` is a number or a (nested) sequence of numbers; else what is wrong."""
    stack = [value]
    while stack:
        x = stack.pop()
        if isinstance(x, (bool, np.bool_)) or (isinstance(x, np.ndarray) and x.dtype.kind == "b"):
            return "true/false are not numbers"
        if isinstance(x, np.ndarray):
            if x.dtype.kind not in _REAL_KINDS:
                stack.extend(x.reshape(-1).tolist())
        elif isinstance(x, (list, tuple)):
            stack.extend(x)
        elif not _is_number(x):
            return ""
    return None


def _nested(value: object) -> bool:
    """Whether ``value`` (numbers, checked) holds sequences in a sequence, or is an array of
    more than one dimension: not one value per joint."""
    if isinstance(value, np.ndarray):
        return value.ndim > 1
    return isinstance(value, (list, tuple)) and any(np.ndim(x) > 0 if isinstance(x, np.ndarray)
                                                     else isinstance(x, (list, tuple))
                                                     for x in value)


def _bound_text(lower: float, strict: bool) -> str:
    return f"{'>' if strict else '>='} {lower:g}"


def _raise(error: ErrorFactory, what: str, problem: str, joint: str | None = None,
           noun: str = "joint", named: bool = True) -> None:
    """Raise ``error``: a class gets ``"<what>: <problem>"`` (``"<what> of joint 'j' <problem>"``
    for one joint's value), a function gets (problem, joint name or None)."""
    if not isinstance(error, type):
        raise error(problem, joint)
    if joint is None:
        raise error(f"{what}: {problem}" if what else problem)
    raise error(f"{what} of {noun} {repr(joint) if named else joint} {problem}")


def joint_vector(
    value: object,
    joint_names: Sequence[str] | int,
    what: str,
    unit: str,
    *,
    lower: float | None = None,
    strict: bool = False,
    error: ErrorFactory = InputError,
    noun: str = "joint",
    why: str = "",
) -> np.ndarray:
    """One finite float per joint [``unit``] from a number (every joint), a sequence of one per
    joint (a one-element list on a longer arm is a wrong length, not a number) or a
    {joint: value} mapping.

    ``joint_names`` are the joints in order (or their count, when they have no names: then a
    mapping is refused). Booleans, text, non-finite values, a wrong length and unknown or missing
    joints are refused naming the joint; with ``lower``, each value must be > ``lower``
    (``strict``) or >= it, ``why`` being said after the bound. ``noun`` names the entries in
    messages ("joint", "moving link"). ``error`` is an error class, called with the message
    ``"<what>: <problem>"``, or a function of (problem, joint name or None) returning the error.
    """
    named = not isinstance(joint_names, int)
    names = list(joint_names) if named else [str(i + 1) for i in range(joint_names)]  # type: ignore[arg-type]
    n = len(names)
    if isinstance(value, Mapping):
        value = _from_mapping(value, names if named else None, what, unit, error, noun)
    why_not = _not_numbers(value)
    if why_not is not None:
        _raise(error, what, f"{value!r} is not a number or a list of numbers"
                            + (f" [{unit}]" if unit else "") + (f"; {why_not}" if why_not else ""))
    if _nested(value):
        _raise(error, what, f"{value!r} is a list of lists; give one number per {noun} (a "
                            f"number for every {noun}, or a list of {n})"
                            + (f" [{unit}]" if unit else ""))
    arr = np.array(value, dtype=float).reshape(-1)
    if np.ndim(value) == 0 and n != 1:  # one number for every joint (a list is per joint)
        arr = np.full(n, arr[0])
    if arr.size != n:
        _raise(error, what, f"has {arr.size} values but the robot has {n} {noun}s"
                            + (f" ({', '.join(names)})" if named else ""))
    for j, x in zip(names, arr):
        bad = not np.isfinite(x)
        if bad or (lower is not None and ((x <= lower) if strict else (x < lower))):
            need = "a finite number" if bad else f"{_bound_text(lower, strict)}{why}"  # type: ignore[arg-type]
            is_ = f"is {x:g} {unit}".rstrip()
            _raise(error, what, f"{is_}; it must be {need}", j, noun, named)
    return arr


def _from_mapping(
    value: Mapping[object, object], names: list[str] | None, what: str, unit: str,
    error: ErrorFactory, noun: str,
) -> list[object]:
    """The values of a {joint: value} mapping in joint order; unknown and missing joints named."""
    if names is None:
        _raise(error, what, f"give a number or a list [{unit}]; these {noun}s have no names")
        return []
    unknown = [str(k) for k in value if k not in names]
    if unknown:
        guess = closest(unknown[0], names) if len(unknown) == 1 else None
        _raise(error, what, f"unknown {noun}(s) {', '.join(unknown)}; {noun}s: {', '.join(names)}"
                            + (f"; did you mean {guess!r}?" if guess else ""))
    missing = [j for j in names if j not in value]
    if missing:
        _raise(error, what, f"no value for {noun}(s) {', '.join(missing)}"
                            + (f" [{unit}]" if unit else ""))
    return [value[j] for j in names]


def check_number(
    value: object,
    what: str,
    unit: str = "",
    *,
    lower: float | None = None,
    strict: bool = False,
    upper: float | None = None,
    integer: bool = False,
    error: ErrorFactory = InputError,
) -> float:
    """``value`` as a float: a finite number (booleans and text refused) [``unit``], whole when
    ``integer``, > ``lower`` (``strict``) or >= it, and <= ``upper``.

    The message reads ``"<what> [<unit>] must be a positive finite number, got -1"``."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in _REAL_KINDS:
        value = value.item()
    name = f"{what} [{unit}]" if unit else what
    if not _is_number(value):
        raise error(f"{name} must be {'a whole number' if integer else 'a number'}, got {value!r}")
    x = float(value)  # type: ignore[arg-type]
    kind = "whole number" if integer else "finite number"
    if lower == 0.0 and strict and upper is None:
        need = f"a positive {kind}"
    else:
        need = f"a {kind}"
        if lower is not None:
            need += f" {_bound_text(lower, strict)}"
        if upper is not None:
            need += f"{' and' if lower is not None else ''} <= {upper:g}"
    bad = not np.isfinite(x) or (integer and not x.is_integer())
    bad = bad or (lower is not None and ((x <= lower) if strict else (x < lower)))
    if bad or (upper is not None and x > upper):
        raise error(f"{name} must be {need}, got {value!r}")
    return x


def check_keys(
    table: Mapping[str, object],
    valid: Iterable[str],
    where: str,
    *,
    section: str | None = None,
    noun: str = "key",
    error: ErrorFactory = InputError,
) -> None:
    """Refuse keys of ``table`` that are not in ``valid``, suggesting the closest valid one:
    ``"exp.toml: unknown key 'durration' in the top level; did you mean 'duration'? valid keys:
    duration, ..."``. ``section`` names the table in the message ("" for the top level)."""
    valid = list(valid)
    unknown = [str(k) for k in table if k not in valid]
    if not unknown:
        return
    place = "" if section is None else (f" in [{section}]" if section else " in the top level")
    guesses = [(k, closest(k, valid)) for k in unknown]
    guesses = [(k, g) for k, g in guesses if g is not None]
    if len(unknown) == 1 and guesses:
        hint = f"; did you mean {guesses[0][1]!r}?"
    elif guesses:
        hint = "; did you mean " + ", ".join(f"{g!r} for {k!r}" for k, g in guesses) + "?"
    else:
        hint = ";"
    nouns = noun if len(unknown) == 1 else f"{noun}s"
    raise error(
        f"{where}: unknown {nouns} {', '.join(repr(k) for k in unknown)}{place}{hint} valid "
        f"{noun}s: {', '.join(valid) or '(none)'}"
    )


def check_duration(duration: float) -> None:
    """A simulated duration must be a positive number of seconds."""
    check_number(duration, "duration", "s", lower=0.0, strict=True)


def check_rate(rate: float, what: str = "control") -> None:
    """A ``what`` rate (control, output) must be a positive number [Hz]."""
    check_number(rate, f"{what} rate", "Hz", lower=0.0, strict=True)


#: Most RK4 steps per control period: at 1 kHz that is a 1 us plant step, far below what the
#: dynamics need, while 1e7 would run a 10 s simulation for hours.
MAX_SUBSTEPS = 1000


def check_substeps(substeps: int, what: str = "substeps",
                   error: ErrorFactory = InputError) -> int:
    """RK4 steps per control period: a whole number in 1 .. :data:`MAX_SUBSTEPS`, as an int."""
    return int(check_number(substeps, what, lower=1.0, upper=MAX_SUBSTEPS, integer=True,
                            error=error))


def units_text(units: Sequence[str]) -> str:
    """Per-joint units as one label, each once: ["rad", "rad", "m"] -> "rad or m"."""
    return " or ".join(dict.fromkeys(units))


def initial_vector(value: object, joint_names: Sequence[str], what: str,
                   units: Sequence[str]) -> np.ndarray:
    """An initial state ``what`` as one float per joint of ``joint_names`` (``units``: each
    joint's, "rad" or "m" say): ``None`` is zeros, a scalar is repeated, a mapping gives one by
    joint name (every joint's); a bad value is refused naming its joint."""
    if value is None:
        return np.zeros(len(joint_names))
    return joint_vector(value, list(joint_names), what, units_text(units))
