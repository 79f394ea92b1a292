"""Worker processes for a build, which the parent can always stop.

``multiprocessing.Pool`` can hang for ever in ``terminate()`` when its workers die under it,
which is exactly what a signal to the whole process group does (``timeout``, systemd, Slurm,
``docker stop`` and Ctrl-C all signal the group). Here the parent owns shutdown:

- Workers ignore SIGINT, SIGTERM and SIGHUP from their first instruction on: they are
  started with these signals ignored (a disposition inherited through fork and exec, while
  the parent keeps them blocked, so that none meant for the parent is lost). A group signal
  therefore reaches only the parent.
- The parent never blocks on a worker: it waits on every worker's pipe *and* its process
  sentinel at once, so a worker that dies (killed, out of memory) is noticed at once.
- Stopping is ``SIGKILL`` and ``join``: workers hold nothing but the scenes in flight,
  everything is written by the parent. A worker whose parent vanished (``kill -9``) sees
  its pipe close and exits.
"""

import multiprocessing
import signal
import traceback
from multiprocessing.connection import wait

from ..errors import BuildError, RemoteTraceback
from ..signals import ignore_in_worker, starting_workers


def _serve(conn, function, initializer, initargs):
    ignore_in_worker()
    initializer(*initargs)
    while True:
        try:
            item = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if item is None:
            return
        key, argument = item
        try:
            reply = (key, True, function(argument), None)
        except Exception as exc:  # sent to the parent, which raises it
            reply = (key, False, exc, traceback.format_exc())
        try:
            conn.send(reply)
        except (BrokenPipeError, EOFError, OSError):
            return
        except Exception:  # an exception that does not pickle: send its text
            conn.send(
                (key, False, RuntimeError(f"{type(reply[2]).__name__}: {reply[2]}"), reply[3])
            )


def _death(process) -> str:
    # A dead process closes its pipes (the sentinel is ready) a moment before it can be reaped.
    for _ in range(100):
        if process.exitcode is not None:
            break
        process.join(0.05)
    code = process.exitcode
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = " (out of memory?)" if -code == signal.SIGKILL else ""
        return f"killed by {name}{hint}"
    return f"exit status {code}"


class WorkerPool:
    """``workers`` spawned processes applying ``function`` to items, results in item order.

    Parameters
    ----------
    workers : int
        Number of processes.
    function : callable
        Module-level function of one argument (picklable, importable under ``spawn``).
    initializer, initargs
        Called once in each worker before the first item.
    in_flight : int
        Items sent to one worker ahead of its results (bounds memory: at most
        ``workers * in_flight`` results exist at once).
    """

    def __init__(self, workers, function, initializer, initargs=(), in_flight=2):
        ctx = multiprocessing.get_context("spawn")
        self.in_flight = int(in_flight)
        self._workers = []
        try:
            with starting_workers():  # they never take a group signal, even while importing
                for _ in range(int(workers)):
                    parent_end, child_end = ctx.Pipe(duplex=True)
                    process = ctx.Process(
                        target=_serve,
                        args=(child_end, function, initializer, initargs),
                        daemon=True,
                        name="jcl-worker",
                    )
                    self._workers.append((process, parent_end))
                    process.start()
                    child_end.close()
        except BaseException:  # a failed start, or that signal: no worker may outlive the pool
            self.kill()
            raise

    def imap(self, items):
        """Yield ``function(item)`` for every item, in order; raise the first worker error."""
        items = list(items)
        window = len(self._workers) * self.in_flight
        busy = [0] * len(self._workers)
        done, sent, given = {}, 0, 0
        while given < len(items):
            while sent < len(items) and sent - given < window:
                free = min(range(len(busy)), key=busy.__getitem__)
                if busy[free] >= self.in_flight:
                    break
                try:
                    self._workers[free][1].send((sent, items[sent]))
                except OSError:  # its pipe is closed: the worker is gone
                    process = self._workers[free][0]
                    raise BuildError(f"a build worker process died ({_death(process)})") from None
                busy[free] += 1
                sent += 1
            if given in done:
                yield done.pop(given)
                given += 1
                continue
            conns = {conn: i for i, (_, conn) in enumerate(self._workers)}
            sentinels = {process.sentinel: i for i, (process, _) in enumerate(self._workers)}
            ready = wait(list(conns) + list(sentinels))
            for handle in ready:
                if handle in conns:
                    i = conns[handle]
                    try:
                        key, ok, value, text = handle.recv()
                    except (EOFError, OSError):
                        process = self._workers[i][0]
                        raise BuildError(
                            f"a build worker process died ({_death(process)})"
                        ) from None
                    busy[i] -= 1
                    if not ok:
                        if text:
                            value.__cause__ = RemoteTraceback(text)
                        raise value
                    done[key] = value
            for handle in ready:
                if handle in sentinels:
                    process, conn = self._workers[sentinels[handle]]
                    if not conn.poll():
                        raise BuildError(f"a build worker process died ({_death(process)})")

    def close(self, timeout=10.0) -> None:
        """Ask every worker to exit, wait up to ``timeout`` seconds, then kill what is left."""
        for _, conn in self._workers:
            try:
                conn.send(None)
            except OSError:
                pass
        for process, _ in self._workers:
            process.join(timeout)
        self.kill()

    def kill(self) -> None:
        """Stop every worker now (SIGKILL) and reap it; never blocks on a worker."""
        for process, _ in self._workers:
            if process.pid is not None and process.exitcode is None:
                process.kill()
        for process, conn in self._workers:
            if process.pid is not None:
                process.join()
            conn.close()
        self._workers = []
