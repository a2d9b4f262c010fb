"""Backends: the local runtime runs the actor classes in-process; Ray runs them in processes and
reports a killed actor as a dead-actor result that the caller can redo."""

import os
import signal
import time

import pytest

from orchestration.execution.restart import RestartPolicy, Retries
from orchestration.execution.runtime import ActorDiedError, LocalRuntime, RuntimeConfigError, make_runtime

POLICY = Retries(RestartPolicy(backoff_s=0.0))  # the pauses of the actors' starts


class Counter:
    def __init__(self, start):
        self.n = start

    def add(self, k):
        self.n += k
        return self.n

    def fail(self):
        raise ValueError("boom")

    def pid(self):
        return os.getpid()

    def sleep(self, s):
        time.sleep(s)
        return s


def test_local_runtime_runs_the_same_classes_in_process():
    with LocalRuntime() as rt:
        a = rt.start_actor(Counter, 10)
        calls = [rt.submit(a, Counter.add, k) for k in (1, 2, 3)]
        done = list(rt.as_completed(calls))
        assert [d.value for d in done] == [11, 13, 16]  # state is kept between calls
        assert [d.call for d in done] == calls
        bad = next(iter(rt.as_completed([rt.submit(a, Counter.fail)])))
        assert isinstance(bad.error, ValueError) and not bad.actor_died
        assert rt.call(a, Counter.pid) == os.getpid()
        b = rt.restart(a, POLICY)
        assert rt.call(b, Counter.add, 0) == 10  # a fresh instance with the same arguments
        dead = next(iter(rt.as_completed([rt.submit(a, Counter.add, 1)])))
        assert dead.actor_died


class LosesTheFirstStarts(LocalRuntime):
    """In-process, but the first `n` actors die before they run (placed on a node going away)."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.lose = n

    def _create(self, actor):
        if self.lose:
            self.lose -= 1
            actor.alive = False
        return super()._create(actor)


def test_an_actor_that_dies_before_it_runs_is_replaced_under_the_policy_it_is_given():
    with LosesTheFirstStarts(2) as rt:
        a = rt.start_running(Counter, 5, retries=Retries(RestartPolicy(max_faults=3, backoff_s=0.0)))
        assert a.alive and a.pid == os.getpid() and rt.call(a, Counter.add, 1) == 6 and rt.actors == [a]
    with LosesTheFirstStarts(1) as rt, pytest.raises(ActorDiedError):  # this policy allows one start only
        rt.start_running(Counter, 5, retries=Retries(RestartPolicy(max_faults=1, backoff_s=0.0)))
    with LosesTheFirstStarts(3) as rt:
        with pytest.raises(ActorDiedError):  # `attempts` caps the starts
            rt.start_running(Counter, 5, retries=Retries(RestartPolicy(max_faults=9, backoff_s=0.0)), attempts=3)
        assert rt.lose == 0 and not rt.actors  # three starts, each dead one stopped and forgotten


def test_an_actors_restarts_pause_on_the_callers_clock_and_count_apart_from_its_work():
    """The starts of an actor wait out the policy's growing pauses through the loop that asked for
    it (its injected sleep), not a sleep of their own, and their faults are not the work's."""
    now, slept = [0.0], []

    def sleep(s: float) -> None:
        slept.append(s)
        now[0] += s

    work = Retries(RestartPolicy(max_faults=3, backoff_s=2.0), clock=lambda: now[0], sleep=sleep)
    with LosesTheFirstStarts(2) as rt:
        a = rt.start_running(Counter, 5, retries=work)
        assert a.alive and rt.call(a, Counter.add, 1) == 6
    assert slept == [2.0, 4.0] and now[0] == 6.0  # two dead starts: the policy's pauses, on the caller's clock
    assert work.total == 0  # nothing counted against the work the actor was for


class Other:
    def add(self, k):
        return k


def test_methods_are_called_by_reference_and_checked_before_anything_is_sent():
    """A method of another class, a missing argument or an unknown keyword fail at the call
    site with the method's signature, before the actor sees anything; so does a bad constructor."""
    with LocalRuntime() as rt:
        a = rt.start_actor(Counter, 0)
        with pytest.raises(TypeError, match="not a method of Counter"):
            rt.submit(a, Other.add, 1)
        with pytest.raises(TypeError, match=r"Counter.add\(self, k\)"):
            rt.submit(a, Counter.add)
        with pytest.raises(TypeError, match="unexpected keyword"):
            rt.submit(a, Counter.add, 1, j=2)
        with pytest.raises(TypeError, match="cannot take these arguments"):
            rt.start_actor(Counter, 1, 2)
        assert rt.call(a, Counter.add, 2) == 2  # nothing of the refused calls reached it


def test_unknown_backend_is_a_clear_error():
    with pytest.raises(RuntimeConfigError, match="unknown backend 'spark'"):
        make_runtime("spark")
    with pytest.raises(RuntimeConfigError, match="--address needs"):
        make_runtime("local", address="127.0.0.1:6379")
    with pytest.raises(RuntimeConfigError, match="cannot reach a Ray cluster"):
        make_runtime("ray", address="127.0.0.1:1")  # fails fast instead of retrying for minutes


@pytest.mark.ray
def test_ray_runtime_results_errors_and_a_killed_actor():
    import sys

    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import the tests
    with make_runtime("ray", num_cpus=2) as rt:
        assert rt.num_cpus == 2
        a = rt.start_actor(Counter, 0, num_cpus=1)
        b = rt.start_actor(Counter, 100, num_cpus=1)
        assert rt.call(a, Counter.add, 5) == 5
        pid_b = rt.call(b, Counter.pid)
        assert pid_b != os.getpid()
        bad = next(iter(rt.as_completed([rt.submit(a, Counter.fail)])))
        assert isinstance(bad.error, ValueError) and "boom" in str(bad.error)
        slow = rt.submit(b, Counter.sleep, 30)
        fast = rt.submit(a, Counter.add, 1)
        first = next(iter(rt.as_completed([slow, fast])))
        assert first.call is fast and first.value == 6  # results come as they complete
        os.kill(pid_b, signal.SIGKILL)
        dead = next(iter(rt.as_completed([slow], timeout=60)))
        assert dead.actor_died and isinstance(dead.error, ActorDiedError)
        b2 = rt.restart(b, POLICY)
        assert rt.call(b2, Counter.add, 1) == 101


@pytest.mark.ray
def test_a_stale_ray_current_cluster_does_not_stop_a_local_ray(monkeypatch):
    """A Ray killed uncleanly leaves RAY_TMPDIR/ray/ray_current_cluster behind; without an address
    the runtime still starts its own local Ray (Ray's address="local"), sized as asked."""
    import shutil
    import sys
    import tempfile
    from pathlib import Path

    import ray
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import the tests
    tmp = Path(tempfile.mkdtemp(prefix="ap-stale-", dir="/tmp"))  # short: Ray's socket paths have a length limit
    try:
        (tmp / "ray").mkdir()
        (tmp / "ray" / "ray_current_cluster").write_text("127.0.0.1:1")  # a cluster that is long gone
        monkeypatch.setenv("RAY_TMPDIR", str(tmp))
        monkeypatch.delenv("RAY_ADDRESS", raising=False)
        assert not ray.is_initialized()
        with make_runtime("ray", num_cpus=1) as rt:
            assert rt.num_cpus == 1
            a = rt.start_running(Counter, 1, num_cpus=1, retries=POLICY)
            assert rt.call(a, Counter.add, 1) == 2
        assert not ray.is_initialized()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
