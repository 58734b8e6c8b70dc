"""Every scanvib error pickles to an equal error, so it crosses a worker pool intact.

The page runs simulations in worker processes; an error that could not be made
again from its pickle broke the pool for every user (issue 23, class 11). The
classes are found by walking ``ScanvibError.__subclasses__()`` after importing
every module of the package, so a class added later is covered without a line
here, and each is made with representative arguments read from its
constructor's signature.
"""

from __future__ import annotations

import importlib
import inspect
import pickle
import pkgutil
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

import pytest

import scanvib
from scanvib import errors
from scanvib.errors import ScanvibError

#: A representative value for each constructor parameter annotation.
SAMPLES: dict[str, Any] = {
    "str": "field.x = 3 is out of range; allowed: 1 to 2",
    "float": 0.125,
    "float | None": 0.375,
    "int": errors.UNSTABLE,
    "int | None": errors.RUNAWAY,
}


def _import_everything() -> None:
    for info in pkgutil.walk_packages(scanvib.__path__, "scanvib."):
        if not info.name.endswith("__main__"):
            importlib.import_module(info.name)


def every_error_class() -> list[type[ScanvibError]]:
    """ScanvibError and each subclass, recursively, over the whole package."""
    _import_everything()
    found, todo = [], [ScanvibError]
    while todo:
        cls = todo.pop()
        if cls not in found:
            found.append(cls)
            todo.extend(cls.__subclasses__())
    return sorted(found, key=lambda c: f"{c.__module__}.{c.__qualname__}")


def _own_init(cls: type) -> Any:
    """The nearest constructor written in scanvib (None: BaseException's, one message)."""
    for klass in cls.__mro__:
        if "__init__" in vars(klass) and klass.__module__.startswith("scanvib"):
            return vars(klass)["__init__"]
    return None


def make(cls: type[ScanvibError]) -> ScanvibError:
    """``cls`` made with a representative value for each constructor parameter."""
    init = _own_init(cls)
    if init is None:
        return cls(SAMPLES["str"])
    args, kwargs = [], {}
    for param in list(inspect.signature(init).parameters.values())[1:]:
        if param.kind in (param.VAR_POSITIONAL, param.VAR_KEYWORD):
            continue
        annotation = param.annotation if isinstance(param.annotation, str) else (
            getattr(param.annotation, "__name__", str(param.annotation))
        )  # fmt: skip
        assert annotation in SAMPLES, (
            f"{cls.__name__}({param.name}: {annotation}): add a representative value to SAMPLES"
        )
        if param.kind == param.KEYWORD_ONLY:
            kwargs[param.name] = SAMPLES[annotation]
        else:
            args.append(SAMPLES[annotation])
    return cls(*args, **kwargs)


def attributes(exc: BaseException) -> dict[str, Any]:
    """The public attributes of an error, instance and class (``exit_status`` included)."""
    names = {n for n in dir(exc) if not n.startswith("_") and n not in ("args", "with_traceback",
                                                                          "add_note")}  # fmt: skip
    return {n: getattr(exc, n) for n in sorted(names) if not callable(getattr(exc, n))}


CLASSES = every_error_class()


def test_the_walk_finds_the_errors_of_every_room() -> None:
    names = {c.__name__ for c in CLASSES}
    assert {"ScanvibError", "ParameterError", "ConfigError", "OutputError", "SimulationError",
            "RunFailedError", "RunRefusedError", "IdentifyError", "LogError"} <= names  # fmt: skip


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_error_pickles_to_an_equal_error(cls: type[ScanvibError]) -> None:
    exc = make(cls)
    exc.detail = [1, 2]  # an attribute set after the constructor is kept too
    back = pickle.loads(pickle.dumps(exc))
    assert type(back) is cls
    assert str(back) == str(exc) and back.args == exc.args
    assert attributes(back) == attributes(exc)
    assert back.exit_status == cls.exit_status and back.detail == [1, 2]


def test_constructor_arguments_are_not_guessed_from_the_message() -> None:
    exc = errors.RunFailedError("the loop is unstable", time=0.0, reason=errors.UNSTABLE)
    back = pickle.loads(pickle.dumps(exc))
    assert (back.time, back.reason, back.exit_status) == (0.0, errors.UNSTABLE, 3)
    refused = pickle.loads(pickle.dumps(errors.RunRefusedError("too slow", errors.SAMPLE_RATE)))
    assert (refused.reason, refused.exit_status) == (errors.SAMPLE_RATE, 2)
    assert pickle.loads(pickle.dumps(errors.diverged(1.5))).time == 1.5
    changed = errors.ConfigError("x")
    changed.exit_status = 4  # an instance's own status survives
    assert pickle.loads(pickle.dumps(changed)).exit_status == 4


def test_errors_cross_a_spawned_process_pool() -> None:
    names = ("RunFailedError", "RunRefusedError", "SimulationError")
    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
        for name in names:  # raised in the worker, pickled back, raised here
            exc = make(getattr(errors, name))
            with pytest.raises(getattr(errors, name)) as info:
                pool.submit(exec, "raise exc", {"exc": exc}).result(timeout=60)
            assert attributes(info.value) == attributes(exc)
        assert pool.submit(str, 7).result(timeout=60) == "7"  # the pool lives on
