"""The project's commands (`python -m wbc.run ...`, `python -m wbc.evaluate ...`) run from a warm interpreter.

An end-to-end test starts a real process for the command it checks, and most of a short run's seconds went to
importing torch, TensorDict (which imports torch._dynamo) and TorchRL: about 7 s alone on the 2-core box, 20 s beside
two trainings. Here a server, started once per pytest worker, imports them once, and every command is a fork of it
that runs its module as `python -m` does (`runpy.run_module(name, run_name="__main__")`, then the interpreter's
exit: `sys.exit`'s status, an uncaught exception's traceback and status 1, non-daemon threads joined, atexit handlers,
the streams flushed; only the teardown of every module is skipped, see `_exit`). The forked process has
its own pid (tests signal it), argv, working directory, environment, stdin, stdout and stderr; the server reports its
wait status, so a process killed by a signal reads as `-signum`, as with `subprocess`.

`run` and `popen` take the argument list a test would give `subprocess` (`[sys.executable, "-m", "wbc.<module>", ...]`)
and fall back to `subprocess` for anything else (`-c` code, scripts) and wherever `WBC_TEST_WARM=0`, which runs every
command in a fresh interpreter (for checking that the two agree). `stdout=PIPE` / `capture_output` are collected in
temporary files and read when the process has ended: a test that must read a line while the command runs uses
`subprocess` itself. A command's stdin is /dev/null unless one is given. What a fork shares with its server and a
fresh interpreter does not: the modules already imported (a module that reads an environment variable at import
time sees the server's environment; what a module prints when imported, such as pybullet's build line, is printed
once, by the server) and the string hash seed.

The server imports, and loads two compiled kernels on toy inputs; it runs no torch computation, so no thread pool
exists to be lost in the fork; then it freezes its objects out of the garbage collector's reach (`gc.freeze`), so
that a fork's collections do not walk, and copy, the server's heap.
"""

from __future__ import annotations

import atexit
import gc
import importlib.util
import json
import os
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading

PRELOAD = ("torch", "tensordict", "torchrl.collectors", "torchrl.objectives", "wandb", "hydra", "wbc.train",
           "wbc.evaluation", "wbc.confio", "matplotlib.pyplot", "pandas")  # TensorDict.from_any imports pandas
MODULES = ("wbc.",)  # the modules (name prefixes) whose `python -m` is forked; anything else runs cold
PIPE, DEVNULL = subprocess.PIPE, subprocess.DEVNULL


def enabled() -> bool:
    return os.environ.get("WBC_TEST_WARM", "1") != "0"


# ---------------------------------------------------------------------------------------------------- the server


def _warm_kernels():
    """Load the compiled LIDAR and collision kernels from numba's cache once, not in every command (each loaded on
    its first call: 2.3 s of a smoke run's profile). Single-threaded; a failure only leaves them to the commands."""
    import numpy as np

    from wbc.sim import lidar, robot

    try:
        lidar.cast_rays(np.zeros((1, 2, 2)), np.ones((1, 2, 2)) * 0.5**0.5, np.zeros((1, 1, 4)), np.ones(1), 0.1, 5.0)
        robot._any_overlap(np.zeros((1, 1, 2)), np.ones((1, 1)), np.zeros((1, 1)), np.ones((1, 2)),
                           np.ones((1, 2)), np.zeros((1, 1, 6)), 0.0)
    except Exception as e:  # noqa: BLE001 - the commands compile what the warm-up could not
        print(f"warm_cli: kernel warm-up skipped ({type(e).__name__}: {e})", file=sys.stderr)


def _serve(sock_path: str):
    """Import PRELOAD, then fork one child per request. Returns only in a child, with its job."""
    for name in PRELOAD:
        try:
            __import__(name)
        except ImportError:  # an optional package (pandas) that is not installed
            pass
    _warm_kernels()
    gc.freeze()  # what the server holds is never collected, so a fork's collections neither scan nor copy it
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    srv.bind(sock_path)
    srv.listen(8)
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    sel = selectors.DefaultSelector()
    sel.register(srv, selectors.EVENT_READ)
    sel.register(sys.stdin, selectors.EVENT_READ)
    running: dict[int, socket.socket] = {}  # child pid -> the connection its status goes back on
    while True:
        for key, _ in sel.select(timeout=0.02):
            if key.fileobj is sys.stdin:  # the pytest worker went away (EOF) or asked to stop
                for pid in running:
                    _kill(pid)
                return None
            conn, _ = srv.accept()
            msg, fds, _, _ = socket.recv_fds(conn, 1 << 20, 3)
            pid = os.fork()
            if pid == 0:  # the child: nothing of the server's survives but the imported modules
                sel.close()
                srv.close()
                for c in running.values():
                    c.close()
                job = json.loads(msg)
                for target, fd in zip((0, 1, 2), fds):
                    os.dup2(fd, target)
                    os.close(fd)
                conn.close()
                return job
            for fd in fds:
                os.close(fd)
            conn.send(str(pid).encode())
            running[pid] = conn
        while running:  # report every child that ended
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            conn = running.pop(pid, None)
            if conn is not None:
                try:
                    conn.send(str(status).encode())
                except OSError:  # the client stopped waiting
                    pass
                conn.close()


def _kill(pid: int):
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _child(job: dict):
    """Become `python -m <module> <args>` in this process, and end as its interpreter would (`_exit`)."""
    import runpy

    for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGCHLD, signal.SIGUSR1, signal.SIGUSR2):
        signal.signal(sig, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    os.chdir(job["cwd"])
    sys.path[0] = job["cwd"]
    os.environ.clear()
    os.environ.update(job["env"])
    module = job["module"]
    sys.modules.pop(module, None)  # a preloaded copy would make runpy warn; __main__ gets its own
    sys.argv = [module, *job["args"]]  # runpy puts the module's file in argv[0]
    sys.stdin = open(0, closefd=False)
    for name in ("stdout", "stderr"):  # fresh streams on fds 1 and 2, buffered as a fresh interpreter's are
        old = getattr(sys, name)
        fd = 1 if name == "stdout" else 2
        line = os.isatty(fd) or name == "stderr"
        setattr(sys, name, open(fd, "w", buffering=1 if line else -1, encoding=old.encoding, errors=old.errors,
                                closefd=False))
    sys.__stdout__, sys.__stderr__ = sys.stdout, sys.stderr
    prof = os.environ.get("WBC_TEST_WARM_PROFILE")  # a file for cProfile's stats of this command
    code = 0
    if importlib.util.find_spec(module) is None:  # what `python -m` says of a module that does not exist
        print(f"{sys.executable}: No module named {module}", file=sys.stderr)
        _exit(1)
    try:
        if not prof:
            runpy.run_module(module, run_name="__main__", alter_sys=True)
        else:
            import cProfile

            p = cProfile.Profile()
            try:
                p.runcall(runpy.run_module, module, run_name="__main__", alter_sys=True)
            finally:
                p.dump_stats(prof)
    except SystemExit as e:  # as the interpreter reads sys.exit's argument
        if e.code is None or isinstance(e.code, int):
            code = e.code or 0
        else:
            print(e.code, file=sys.stderr)
            code = 1
    except BaseException as e:  # an uncaught exception: its traceback and status 1 (KeyboardInterrupt: SIGINT)
        sys.excepthook(type(e), e, e.__traceback__)
        code = -signal.SIGINT if isinstance(e, KeyboardInterrupt) else 1
    _exit(code)


def _exit(code: int):
    """The interpreter's exit up to its teardown: non-daemon threads joined, atexit handlers, a garbage collection
    (finalisers of what is unreachable), the streams flushed. Tearing down the modules the server imported took
    5.4 s a fork here beside two trainings (0.25 s without), and nothing a command writes depends on it."""
    for t in threading.enumerate():
        if t is not threading.main_thread() and not t.daemon:
            t.join()
    atexit._run_exitfuncs()
    gc.collect()
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except (OSError, ValueError):
            pass
    if code < 0:  # ended by a signal, as CPython does for an uncaught KeyboardInterrupt
        signal.signal(-code, signal.SIG_DFL)
        os.kill(os.getpid(), -code)
    os._exit(code & 0xFF)


# ---------------------------------------------------------------------------------------------------- the client


class _Server:
    def __init__(self):
        self.dir = tempfile.mkdtemp(prefix="wbc-warm-")
        self.sock = os.path.join(self.dir, "s")
        self.proc = subprocess.Popen([sys.executable, __file__, "--serve", self.sock], stdin=PIPE, stdout=PIPE,
                                     text=True)
        line = self.proc.stdout.readline()
        if line.strip() != "ready":
            raise RuntimeError(f"the warm command server did not start (exit {self.proc.wait()})")
        atexit.register(self.close)

    def start(self, module: str, args: list[str], cwd, env, fds: list[int]) -> tuple[int, socket.socket]:
        conn = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        conn.connect(self.sock)
        job = {"module": module, "args": [str(a) for a in args], "cwd": str(cwd or os.getcwd()),
               "env": dict(os.environ if env is None else env)}
        socket.send_fds(conn, [json.dumps(job).encode()], fds)
        return int(conn.recv(64)), conn

    def close(self):
        if self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=30)
        shutil.rmtree(self.dir, ignore_errors=True)


_server: _Server | None = None
_lock = threading.Lock()


def _get_server() -> _Server:
    global _server
    with _lock:
        if _server is None or _server.proc.poll() is not None:
            _server = _Server()
        return _server


class Process:
    """What a test uses of `subprocess.Popen`: pid, poll, wait, send_signal, terminate, kill, communicate."""

    def __init__(self, module, args, cwd=None, env=None, stdin=None, stdout=None, stderr=None, text=False):
        self.args, self.text, self.returncode = [sys.executable, "-m", module, *args], text, None
        self._files: dict[str, object] = {}
        fds, opened = [], []

        def fd_for(name, spec, mode):
            if spec is None:  # inherit, as subprocess does (stdin is never inherited: None means /dev/null)
                return {"stdout": 1, "stderr": 2}[name]
            if spec == DEVNULL:
                f = open(os.devnull, mode)
                opened.append(f)
                return f.fileno()
            if spec == PIPE:  # collected at exit
                f = tempfile.TemporaryFile()
                self._files[name] = f
                return f.fileno()
            if spec == subprocess.STDOUT:
                return fds[1]
            return spec if isinstance(spec, int) else spec.fileno()

        fds.append(fd_for("stdin", DEVNULL if stdin is None else stdin, "r"))
        fds.append(fd_for("stdout", stdout, "w"))
        fds.append(fd_for("stderr", stderr, "w"))
        self.pid, self._conn = _get_server().start(module, args, cwd, env, fds)
        for f in opened:
            f.close()

    def poll(self):
        if self.returncode is None:
            self._conn.setblocking(False)
            try:
                self._status(self._conn.recv(64))
            except BlockingIOError:
                pass
            finally:
                if self.returncode is None:
                    self._conn.setblocking(True)
        return self.returncode

    def wait(self, timeout=None):
        if self.returncode is None:
            self._conn.settimeout(timeout)
            try:
                self._status(self._conn.recv(64))
            except TimeoutError:
                raise subprocess.TimeoutExpired(self.args, timeout) from None
        return self.returncode

    def _status(self, data: bytes):
        self._conn.close()
        if not data:
            raise RuntimeError("the warm command server went away")
        self.returncode = os.waitstatus_to_exitcode(int(data))

    def send_signal(self, sig):
        if self.returncode is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:  # it ended and the server reaped it; wait() has its status
                pass

    def terminate(self):
        self.send_signal(signal.SIGTERM)

    def kill(self):
        self.send_signal(signal.SIGKILL)

    def _read(self, name):
        f = self._files.get(name)
        if f is None:
            return None
        f.seek(0)
        data = f.read()
        f.close()
        return data.decode(errors="replace") if self.text else data

    def communicate(self, timeout=None):
        self.wait(timeout)
        return self._read("stdout"), self._read("stderr")


def _module(argv) -> tuple[str, list[str]] | None:
    argv = [str(a) for a in argv]
    if len(argv) >= 3 and argv[0] == sys.executable and argv[1] == "-m" and argv[2].startswith(MODULES):
        return argv[2], argv[3:]
    return None


def popen(argv, **kw):
    """`subprocess.Popen(argv, **kw)`, forked from the warm server where argv is `python -m wbc.<module> ...`."""
    target = _module(argv)
    if target is None or not enabled():
        return subprocess.Popen(argv, **kw)
    return Process(*target, **kw)


def run(argv, *, capture_output=False, timeout=None, check=False, **kw):
    """`subprocess.run(argv, ...)`, forked from the warm server where argv is `python -m wbc.<module> ...`."""
    target = _module(argv)
    if target is None or not enabled():
        return subprocess.run(argv, capture_output=capture_output, timeout=timeout, check=check, **kw)
    if capture_output:
        kw["stdout"] = kw["stderr"] = PIPE
    p = Process(*target, **kw)
    try:
        out, err = p.communicate(timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
        raise
    done = subprocess.CompletedProcess(p.args, p.returncode, out, err)
    if check:
        done.check_returncode()
    return done


if __name__ == "__main__" and sys.argv[1:2] == ["--serve"]:
    sys.path[0] = os.getcwd()  # as `python -m` has it, not this file's folder
    job = _serve(sys.argv[2])
    if job is None:
        sys.exit(0)
    _child(job)
