"""meshseg.parallel.in_child: work in a forked child, its result or its error back here."""

from __future__ import annotations

import os

import numpy as np
import pytest

from meshseg import parallel
from meshseg.errors import StageError

pytestmark = pytest.mark.skipif(not parallel.can_fork(), reason="needs fork")


def test_the_result_comes_back_from_another_process():
    data = np.arange(10)
    wait = parallel.in_child(lambda a, b: (os.getpid(), a.sum() * b), data, 3)
    pid, value = wait()
    assert pid != os.getpid()  # it ran in the child
    assert value == 135


class Unpicklable(Exception):
    def __init__(self, handle):
        super().__init__("cannot cross")
        self.handle = handle

    def __reduce__(self):
        raise TypeError("not picklable")


def raise_stage_error():
    raise StageError("stages[3] (embed): the member failed")


def raise_unpicklable():
    raise Unpicklable(lambda: None)


def test_an_error_in_the_child_is_raised_here_as_it_was():
    with pytest.raises(StageError, match=r"stages\[3\] \(embed\): the member failed"):
        parallel.in_child(raise_stage_error)()


def test_an_error_that_cannot_be_sent_back_comes_with_the_childs_traceback():
    with pytest.raises(RuntimeError, match=r"(?s)worker failed:.*Unpicklable: cannot cross"):
        parallel.in_child(raise_unpicklable)()


def test_a_child_that_dies_is_reported():
    with pytest.raises(RuntimeError, match=r"died before it answered \(exit code 3\)"):
        parallel.in_child(os._exit, 3, name="dies")()


def test_cpus_lent_to_a_child_are_not_handed_out_again(monkeypatch):
    monkeypatch.setattr(parallel, "available_cpus", lambda: 4)
    monkeypatch.setattr(parallel.multiprocessing, "parent_process", lambda: None)
    assert parallel.default_n_jobs(5000, 1500) == 4
    with parallel.cpus_lent(1):
        assert parallel.default_n_jobs(5000, 1500) == 3
        with parallel.cpus_lent(3):
            assert parallel.default_n_jobs(5000, 1500) == 1
    assert parallel.default_n_jobs(5000, 1500) == 4


def test_a_result_that_does_not_pickle_is_said_so():
    with pytest.raises(parallel.ResultNotSent, match="pickle"):
        parallel.in_child(lambda: lambda: None)()


def test_stop_ends_a_child_that_is_not_waited_for():
    import multiprocessing
    import time

    wait = parallel.in_child(time.sleep, 30)
    (child,) = multiprocessing.active_children()
    wait.stop()
    assert not child.is_alive()
    assert multiprocessing.active_children() == []
