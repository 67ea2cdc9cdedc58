"""Two processes on one cache: a stage another process is running is waited for and its result taken, not run
again into the same directory (``stages.execute``'s lock)."""

import json
import subprocess
import sys
import textwrap
import threading

from lookaround_models.detector import stages
from lookaround_models.detector.stages import WAITING, Task


def _holder(task: Task, then: str) -> subprocess.Popen:
    """A process that takes ``task``'s lock, says so, then runs ``then`` (Python; ``d`` is the stage dir)."""
    code = textwrap.dedent(f"""
        import fcntl, json, os, sys, time
        d = {str(task.dir)!r}
        lock = open(os.path.join(d, "lock"), "a")
        fcntl.flock(lock, fcntl.LOCK_EX)
        print("locked", flush=True)
        """) + textwrap.dedent(then)
    p = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert p.stdout.readline().strip() == "locked"
    return p


def test_a_stage_another_process_runs_is_waited_for_and_its_result_taken(tmp_path, monkeypatch):
    task = Task("probe", {"n": 1}, str(tmp_path))
    task.dir.mkdir(parents=True)
    # The other process holds the stage's lock until told, then writes the result as execute does.
    other = _holder(
        task,
        """
        sys.stdin.readline()
        open(os.path.join(d, "result.json"), "w").write(json.dumps({"by": "other"}))
        """,
    )
    try:
        ran = []
        monkeypatch.setitem(stages.STAGES, "probe", lambda p, out: ran.append(out) or {"by": "this"})
        real_print = print

        def release_when_waiting(*a, **k):  # told to finish once this process waits (not after a sleep)
            real_print(*a, **k)
            if WAITING in " ".join(map(str, a)):
                other.stdin.write("go\n")
                other.stdin.flush()

        monkeypatch.setattr("builtins.print", release_when_waiting)
        out: dict = {}
        t = threading.Thread(target=lambda: out.update(stages.execute(task)), daemon=True)
        t.start()
        t.join(timeout=60)
        assert not t.is_alive(), "execute did not return after the other process finished"
        assert other.wait(timeout=30) == 0
        assert out == {"by": "other", "_cached": True}
        assert ran == []  # the stage did not run a second time
        assert json.loads((task.dir / "result.json").read_text()) == {"by": "other"}
    finally:
        other.kill()


def test_a_lock_left_by_a_killed_process_does_not_stop_the_stage(tmp_path, monkeypatch):
    task = Task("probe", {"n": 2}, str(tmp_path))
    task.dir.mkdir(parents=True)
    holder = _holder(task, "time.sleep(600)")
    holder.kill()  # kill -9 mid-stage: the kernel drops its lock
    holder.wait(timeout=30)
    monkeypatch.setitem(stages.STAGES, "probe", lambda p, out: {"by": "this"})
    result = stages.execute(task)
    assert (result["by"], result["_cached"]) == ("this", False)
