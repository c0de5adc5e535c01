"""Hardening of the plant FMU: sanitizer builds, a C host that drives the binary, fuzzing, valgrind.

An FMU runs inside other people's processes, where a crash loses their whole simulation. This
package builds

- the CablePlatform FMU with AddressSanitizer and UndefinedBehaviorSanitizer
  (:func:`sanitized_fmu`, a variant of :func:`fmus.plant_fmu`), and
- ``fmi2_host``, a small C program (the ``*.c`` files beside this module) that ``dlopen``\\ s the
  FMU binary and drives it: ``fuzz SEED CASES`` (seeded random call sequences in allowed and
  forbidden orders), ``run STEPS REPEAT`` (a plain co-simulation, for valgrind), ``registry``
  (freed, foreign and NULL handles) and ``threads T LOOPS``. It is compiled against the
  ``variables.h``/``variables.c`` generated for the same FMU, so variable names, value
  references and ranges have one source.
- ``fmi3_host``, the same program for the FMI 3.0 build (``fmi_version=3``): ``fuzz``, ``run``
  and ``registry`` with the same JSON summaries (FMI 3.0 has no allocator callbacks: leaks are
  the sanitizers' and valgrind's to find; the registry's lock is FMI 2.0's ``threads`` run).

Both are one source (``host.c``, ``fuzz.c``, ``run.c``, ``main.c``) over a small FMI-version
adapter (``host.h``) that ``fmi2.c`` and ``fmi3.c`` implement; each version's random calls of the
fuzz campaign are ``fmi2_fuzz.c`` and ``fmi3_fuzz.c``.

:func:`fuzz`, :func:`valgrind` and :func:`run_host` run it and parse the JSON line it prints.
``benchmarks/fuzz_fmu.py`` runs the large fuzz campaign.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from fmus import build_dir, plant_fmu
from fmus.build.compiler import BuildError, c_compiler, fmi_include_dir, platform_folder
from fmus.build.sources import check_fmi_version

__all__ = [
    "SANITIZE_FLAGS",
    "TSAN_FLAGS",
    "VARIANTS",
    "Host",
    "HostRun",
    "build_host",
    "fuzz",
    "run_host",
    "sanitized_fmu",
    "sanitized_python_env",
    "sanitizer_env",
    "valgrind",
    "valgrind_available",
]

HERE = Path(__file__).parent
HOST_SOURCES = {v: ("host.c", "fuzz.c", "run.c", "main.c", "rng.c", f"fmi{v}.c", f"fmi{v}_fuzz.c")
                for v in (2, 3)}
HOST_HEADERS = {v: ("host.h", "fuzz.h", "rng.h", f"fmi{v}.h") for v in (2, 3)}
# float-cast-overflow is not part of gcc's "undefined" group; -fno-sanitize-recover makes every
# finding fatal, so a report can never scroll by unnoticed.
SANITIZE_FLAGS = ("-fsanitize=address,undefined", "-fsanitize=float-cast-overflow",
                  "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g")
TSAN_FLAGS = ("-fsanitize=thread", "-fno-omit-frame-pointer", "-g")
# build variants: FMU tag and the flags of both the FMU and the host
VARIANTS: dict[str, tuple[str, ...]] = {"asan": SANITIZE_FLAGS, "tsan": TSAN_FLAGS, "plain": ()}
HOST_FLAGS = ("-std=c11", "-O2", "-g", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-pthread")
# Distinct exit codes, so a sanitizer abort is told apart from a failed check (exit 1).
ASAN_EXIT, UBSAN_EXIT, VALGRIND_EXIT, TSAN_EXIT = 86, 87, 88, 89
REPORT_MARKERS = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:",
                  "SUMMARY: UndefinedBehaviorSanitizer", "WARNING: ThreadSanitizer")


@dataclass(frozen=True)
class Host:
    """A built ``fmi2_host`` (or ``fmi3_host``) and the FMU binary it drives."""

    exe: Path
    library: Path
    fmu: Path
    variant: str
    fmi_version: int = 2

    @property
    def sanitized(self) -> bool:
        """Built with a sanitizer (``asan`` or ``tsan``)."""
        return self.variant != "plain"


@dataclass
class HostRun:
    """One run of ``fmi2_host``: exit code, output and the parsed JSON summary."""

    args: list[str]
    returncode: int
    stdout: str
    stderr: str
    seconds: float
    summary: dict | None = field(default=None)

    @property
    def sanitizer_reports(self) -> list[str]:
        """Lines of stderr in which a sanitizer reported something."""
        return [line for line in self.stderr.splitlines()
                if any(marker in line for marker in REPORT_MARKERS)]

    @property
    def crashed(self) -> bool:
        """Killed by a signal, aborted by a sanitizer, or no summary printed."""
        return (self.returncode < 0 or self.returncode in (ASAN_EXIT, UBSAN_EXIT, TSAN_EXIT)
                or self.summary is None)


def _check_variant(variant: str) -> tuple[str, ...]:
    if variant not in VARIANTS:
        raise ValueError(f"unknown build variant {variant!r}; use one of {sorted(VARIANTS)}")
    return VARIANTS[variant]


def sanitized_fmu(max_nodes: int | None = None, rebuild: bool = False,
                  variant: str = "asan", fmi_version: int = 2) -> Path:
    """The CablePlatform FMU built with sanitizers.

    Parameters
    ----------
    max_nodes : int, optional
        Node slots per cable compiled in (as for :func:`fmus.plant_fmu`).
    rebuild : bool
        Build even when the cached FMU is up to date.
    variant : {"asan", "tsan"}
        AddressSanitizer with UndefinedBehaviorSanitizer, or ThreadSanitizer.
    fmi_version : {2, 3}
        The FMI 2.0 or the FMI 3.0 build.

    Returns
    -------
    Path
        The FMU (cached in :func:`fmus.build_dir` as ``CablePlatform_asan.fmu`` etc.). Its
        binary needs the sanitizer runtime in the process: load it from :func:`build_host`'s
        host, not from Python.
    """
    flags = _check_variant(variant)
    if not flags:
        raise ValueError("variant 'plain' has no sanitizer: use fmus.plant_fmu()")
    return plant_fmu(max_nodes=max_nodes, rebuild=rebuild, extra_flags=flags, tag=variant,
                     fmi_version=fmi_version)


def _digest(*parts: bytes) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(hashlib.sha256(part).digest())
    return h.hexdigest()


def _compile(cmd: list[str]) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError("compiling the FMI host failed:\n" + " ".join(cmd) + "\n" + proc.stdout
                         + proc.stderr)


def build_host(variant: str = "asan", max_nodes: int | None = None,
               rebuild: bool = False, fmi_version: int = 2) -> Host:
    """Build (cached) ``fmi2_host`` (``fmi3_host``) and unpack the FMU it drives.

    Parameters
    ----------
    variant : {"asan", "tsan", "plain"}
        A sanitized FMU and a host compiled with the same sanitizer flags (the runtime must be
        in the executable), or the plain FMU of :func:`fmus.plant_fmu` with a plain host (for
        valgrind).
    max_nodes : int, optional
        Node slots per cable of the FMU variant.
    rebuild : bool
        Rebuild the FMU and the host even when they are up to date.
    fmi_version : {2, 3}
        Drive the FMI 2.0 build with ``fmi2_host`` or the FMI 3.0 build with ``fmi3_host``.

    Returns
    -------
    Host
        Paths of the executable, the FMU binary it loads, and the FMU.
    """
    extra = _check_variant(variant)
    check_fmi_version(fmi_version)
    if fmi_version == 3 and variant == "tsan":
        raise ValueError("fmi3_host has no threads mode: the registry's lock is shared glue, "
                         "checked by fmi2_host's (build_host('tsan'))")
    fmu = (sanitized_fmu(max_nodes, rebuild, variant, fmi_version) if extra
           else plant_fmu(max_nodes, rebuild, fmi_version=fmi_version))
    cc = c_compiler()
    flags = HOST_FLAGS + extra
    host_sources = HOST_SOURCES[fmi_version]
    sources = [(HERE / name).read_bytes()
               for name in host_sources + HOST_HEADERS[fmi_version]]
    stamp_fmu = Path(str(fmu) + ".digest")
    fmu_digest = stamp_fmu.read_bytes() if stamp_fmu.exists() else fmu.read_bytes()
    digest = _digest(*sources, fmu_digest, repr((flags, cc)).encode())
    out = build_dir() / "harness" / fmu.stem
    exe = out / f"fmi{fmi_version}_host"
    stamp = Path(str(exe) + ".digest")
    ident = "CablePlatform"
    suffix = {"win64": ".dll", "win32": ".dll", "darwin64": ".dylib"}.get(platform_folder(), ".so")
    library = out / "fmu" / "binaries" / platform_folder(fmi_version) / f"{ident}{suffix}"
    out.mkdir(parents=True, exist_ok=True)
    with open(build_dir() / ".harness.lock", "w") as lock:  # parallel fuzz workers, tests
        fcntl.flock(lock, fcntl.LOCK_EX)
        if rebuild or not (exe.exists() and library.exists() and stamp.exists()
                           and stamp.read_text() == digest):
            shutil.rmtree(out / "fmu", ignore_errors=True)
            with zipfile.ZipFile(fmu) as z:
                z.extractall(out / "fmu")
            src = out / "fmu" / "sources"
            partial = out / f".{exe.name}.{os.getpid()}.partial"
            try:
                _compile([cc, *flags, f"-I{src}", f"-I{fmi_include_dir(fmi_version)}",
                          f"-I{HERE}", "-o", str(partial), *(str(HERE / n) for n in host_sources),
                          str(src / "variables.c"), "-ldl", "-lm"])
                os.replace(partial, exe)
            finally:
                partial.unlink(missing_ok=True)
            stamp.write_text(digest)
    return Host(exe=exe, library=library, fmu=fmu, variant=variant, fmi_version=fmi_version)


def sanitizer_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for a sanitized run: stop at the first report, leak checks on, distinct
    exit codes (see ``ASAN_EXIT``, ``UBSAN_EXIT``)."""
    env = dict(os.environ if base is None else base)
    env["ASAN_OPTIONS"] = (f"halt_on_error=1:detect_leaks=1:exitcode={ASAN_EXIT}"
                           ":abort_on_error=0:symbolize=1")
    env["UBSAN_OPTIONS"] = f"halt_on_error=1:print_stacktrace=1:exitcode={UBSAN_EXIT}"
    env["TSAN_OPTIONS"] = f"halt_on_error=1:exitcode={TSAN_EXIT}"
    env.pop("LD_PRELOAD", None)
    return env


def sanitized_python_env(variable: str, library: Path) -> dict[str, str] | None:
    """Environment of a Python child that loads the sanitized ``library`` (named to its loader
    by the environment ``variable``, e.g. ``CABLECAM_STATICS_LIBRARY``) with the ASan runtime
    preloaded, every finding fatal; None when the compiler has no ASan runtime."""
    asan = subprocess.run(["cc", "-print-file-name=libasan.so"], capture_output=True,
                          text=True).stdout.strip()
    if not os.path.isabs(asan) or not os.path.exists(asan):
        return None
    return {**os.environ, "PYTHONPATH": str(HERE.parents[1]), variable: str(library),
            "LD_PRELOAD": asan, "PYTHONMALLOC": "malloc",
            "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
            "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}


def _summary(stdout: str) -> dict | None:
    try:
        return json.loads(stdout[stdout.rindex('{"mode"'):])
    except ValueError:  # no summary, or a truncated one (the host died)
        return None


def run_host(host: Host, *args: str | int, prefix: tuple[str, ...] = (),
             timeout: float | None = None) -> HostRun:
    """Run ``fmi2_host LIBRARY ARGS...`` (optionally under ``prefix``, e.g. valgrind).

    Parameters
    ----------
    host : Host
        From :func:`build_host`.
    *args : str or int
        Mode and its arguments, e.g. ``"fuzz", 1, 400``.
    prefix : tuple of str
        Command put in front (``valgrind ...``).
    timeout : float, optional
        Seconds before the run is killed (:class:`subprocess.TimeoutExpired` then).

    Returns
    -------
    HostRun
        Exit code, output, wall time and the parsed summary (None when none was printed).
    """
    cmd = [*prefix, str(host.exe), str(host.library), *map(str, args)]
    env = sanitizer_env() if host.sanitized else None
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    run = HostRun(cmd, proc.returncode, proc.stdout, proc.stderr, time.perf_counter() - t0)
    run.summary = _summary(proc.stdout)
    return run


def fuzz(seed: int, cases: int, first: int = 0, host: Host | None = None,
         timeout: float | None = None) -> HostRun:
    """Fuzz the sanitized FMU: ``cases`` seeded cases starting at case number ``first``.

    A case is reproducible on its own: ``fmi2_host LIB fuzz SEED 1 CASE trace`` replays it
    with a trace of every call on stderr.

    Parameters
    ----------
    seed : int
        Seed of the campaign (case k uses the stream (seed, k)).
    cases : int
        Number of cases.
    first : int
        Number of the first case.
    host : Host, optional
        Default: the sanitized host of :func:`build_host`.
    timeout : float, optional
        Seconds before the run is killed.

    Returns
    -------
    HostRun
        With ``summary`` holding cases, calls, per-status counts, rejected calls with and
        without a log message, inconsistencies and per-function [ok, rejected] counts.
    """
    if seed < 0 or cases < 0 or first < 0:
        raise ValueError(f"seed, cases and first must be non-negative, got {seed}, {cases}, "
                         f"{first}")
    return run_host(host or build_host("asan"), "fuzz", seed, cases, first,
                    timeout=timeout)


def valgrind_available() -> bool:
    """Whether ``valgrind`` is on the PATH."""
    return shutil.which("valgrind") is not None


def valgrind(steps: int = 1000, repeat: int = 2, host: Host | None = None,
             timeout: float | None = None) -> HostRun:
    """valgrind memcheck of ``fmi2_host run STEPS REPEAT`` on the plain FMU.

    Parameters
    ----------
    steps : int
        Co-simulation steps of 1 ms per run.
    repeat : int
        Instantiate-to-free runs in the one process.
    host : Host, optional
        Default: the plain host of :func:`build_host` (valgrind and ASan do not mix).
    timeout : float, optional
        Seconds before the run is killed.

    Returns
    -------
    HostRun
        Its stderr holds valgrind's report ("ERROR SUMMARY", "definitely lost", ...); the exit
        code is ``VALGRIND_EXIT`` when memcheck found errors or definite/indirect leaks.
    """
    if not valgrind_available():
        raise FileNotFoundError("valgrind is not installed (apt-get install valgrind)")
    host = host or build_host("plain")
    if host.sanitized:
        raise ValueError("run valgrind on the plain host (build_host('plain')): "
                         "AddressSanitizer and valgrind cannot share a process")
    prefix = ("valgrind", "--tool=memcheck", "--leak-check=full",
              "--errors-for-leak-kinds=definite,indirect",
              "--show-leak-kinds=definite,indirect", f"--error-exitcode={VALGRIND_EXIT}")
    return run_host(host, "run", steps, repeat, prefix=prefix, timeout=timeout)
