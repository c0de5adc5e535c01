"""Hardening of the plant FMU (see docs/modelling.md): it runs inside other people's processes,
so whatever a host does, it answers a status and a log message and never crashes.

The FMU is built with AddressSanitizer + UndefinedBehaviorSanitizer and driven by ``fmi2_host``
(C, in fmus/harness/): seeded fuzzing of call sequences and parameters, the instance registry
with freed / foreign / NULL handles, threads under ThreadSanitizer, and valgrind memcheck of a
plain run. The large campaign (>= 10,000 cases) is ``benchmarks/fuzz_fmu.py``.
"""

from __future__ import annotations

import math
import shutil

import pytest

from fmus import harness
from fmus.table import default_array

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler")

FUZZ_SEED = 20240607
FUZZ_CASES = 300
# Functions the FMU does not provide (capability flags false): every call must be rejected.
NEVER_OK = {"fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives",
            "fmi2GetRealOutputDerivatives", "fmi2CancelStep", "fmi2GetStatus",
            "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus"}
# No component argument (GetTypesPlatform, GetVersion) or nothing to answer (FreeInstance).
NO_STATUS = {"fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2FreeInstance"}


@pytest.fixture(scope="module")
def asan_host() -> harness.Host:
    return harness.build_host("asan")


@pytest.fixture(scope="module")
def plain_host() -> harness.Host:
    return harness.build_host("plain")


@pytest.fixture(scope="module")
def fuzz_run(asan_host: harness.Host) -> harness.HostRun:
    return harness.fuzz(FUZZ_SEED, FUZZ_CASES, host=asan_host, timeout=600)


def _tail(run: harness.HostRun) -> str:
    return run.stderr[-3000:]


@pytest.mark.slow
def test_the_sanitizers_are_really_on(asan_host):
    # the host commits a heap overflow and a signed overflow on purpose: both must be reported
    for mode, marker, code in (("selftest-asan", "AddressSanitizer: heap-buffer-overflow",
                                harness.ASAN_EXIT),
                               ("selftest-ubsan", "signed integer overflow", harness.UBSAN_EXIT)):
        run = harness.run_host(asan_host, mode)
        assert run.returncode == code, _tail(run)
        assert any(marker in line for line in run.sanitizer_reports), _tail(run)
        assert run.crashed
    # and the FMU binary itself is instrumented, not only the host
    binary = asan_host.library.read_bytes()
    assert b"__asan_report" in binary and b"__ubsan_handle" in binary


@pytest.mark.slow
def test_fuzz_no_crash_and_no_sanitizer_report(fuzz_run):
    assert not fuzz_run.crashed, _tail(fuzz_run)
    assert fuzz_run.sanitizer_reports == []
    assert fuzz_run.returncode == 0, (fuzz_run.summary or {}).get("problems")
    assert fuzz_run.summary["cases"] == FUZZ_CASES


@pytest.mark.slow
def test_fuzz_every_rejected_call_answers_error_with_a_message(fuzz_run):
    s = fuzz_run.summary
    st = s["status"]
    assert s["inconsistencies"] == 0, s["problems"]
    assert s["rejected_without_message"] == 0
    # only ok, error or fatal; every rejection is counted in exactly one way
    assert st["warning"] == st["discard"] == st["pending"] == st["other"] == 0
    assert s["rejected"] == st["error"] + st["fatal"]
    assert s["rejected"] == (s["rejected_with_message"] + s["rejected_without_message"]
                             + s["rejected_unreachable"])
    # unreachable = no logger exists: dead/foreign/NULL handles, instances without a logger
    assert s["rejected_unreachable"] < 0.35 * s["rejected"]
    assert s["leaked_blocks"] == 0


@pytest.mark.slow
def test_fuzz_exercises_rejections_and_deep_paths(fuzz_run):
    # so the previous tests cannot pass vacuously
    s = fuzz_run.summary
    assert s["calls"] > 50 * FUZZ_CASES
    assert s["status"]["error"] > 0.05 * s["calls"]
    assert s["must_reject"] > 0.8 * s["rejected"]  # most rejections were forbidden calls
    functions = s["functions"]
    for name, (ok, rejected) in functions.items():
        if name in NO_STATUS:
            continue
        assert rejected > 0, f"{name} was never rejected"
        if name not in NEVER_OK:
            assert ok > 0, f"{name} never succeeded"
        else:
            assert ok == 0, f"{name} succeeded although the FMU does not provide it"
    assert s["inits_ok"] > FUZZ_CASES / 2
    assert s["steps_ok"] > 3 * FUZZ_CASES
    assert s["me_steps_ok"] > 20
    assert s["restores_checked"] > 50  # FMU state round trips compared value by value
    assert s["unchanged_checked"] > 500  # rejected calls shown to change nothing
    assert s["dead_handle_calls"] > 100
    assert s["alloc_failures_injected"] > 0


@pytest.mark.slow
def test_fuzz_is_reproducible_and_splits_into_chunks(plain_host):
    whole = harness.fuzz(5, 10, host=plain_host, timeout=300)
    again = harness.fuzz(5, 10, host=plain_host, timeout=300)
    parts = [harness.fuzz(5, 5, first=f, host=plain_host, timeout=300) for f in (0, 5)]
    other = harness.fuzz(6, 10, host=plain_host, timeout=300)
    for run in (whole, again, *parts, other):
        assert run.returncode == 0, (run.summary or {}).get("problems") or _tail(run)

    def key(s: dict) -> tuple:
        return s["calls"], tuple(sorted(s["status"].items())), s["rejected_with_message"]

    assert key(whole.summary) == key(again.summary)
    assert whole.summary["calls"] == sum(p.summary["calls"] for p in parts)
    assert key(other.summary) != key(whole.summary)


@pytest.mark.slow
def test_registry_freed_foreign_and_null_handles(asan_host):
    # use after free, double free of instances and FMU states, foreign pointers, NULL: every
    # entry point answers fmi2Error (without a logger: none is reachable) and nothing breaks
    run = harness.run_host(asan_host, "registry", timeout=120)
    assert not run.crashed and run.sanitizer_reports == [], _tail(run)
    assert run.returncode == 0, _tail(run)
    assert run.summary["failures"] == 0
    assert run.summary["checks"] > 400


@pytest.mark.slow
def test_registry_is_thread_safe():
    # four threads instantiate, step, take states and free at once; ThreadSanitizer watches the
    # shared registry
    host = harness.build_host("tsan")
    run = harness.run_host(host, "threads", 4, 10, timeout=300)
    assert not run.crashed and run.sanitizer_reports == [], _tail(run)
    assert run.returncode == 0 and run.summary["failures"] == 0, _tail(run)
    assert run.summary["calls"] > 4 * 10 * 8


@pytest.mark.slow
@pytest.mark.skipif(not harness.valgrind_available(),
                    reason="valgrind is not installed (.ci/run installs it)")
def test_valgrind_memcheck_two_runs_of_1000_steps(plain_host):
    _memcheck_clean(harness.valgrind(1000, 2, host=plain_host, timeout=600), 2 * 100)


def _memcheck_clean(run: harness.HostRun, finite_checks: int) -> None:
    """A valgrind run of 1000 steps, twice: no memory error, nothing lost, every check passed,
    and the platform hovered near its start (p1) under torques close to the hold."""
    assert run.returncode == 0, _tail(run)
    assert "ERROR SUMMARY: 0 errors" in run.stderr, _tail(run)
    assert ("definitely lost: 0 bytes" in run.stderr
            or "All heap blocks were freed" in run.stderr), _tail(run)
    s = run.summary
    assert s["failures"] == 0 and s["steps"] == 1000 and s["repeat"] == 2
    assert s["finite_checks"] == finite_checks
    start = default_array("platform.r_start[{k}]")
    assert all(math.isfinite(v) for v in s["platform_r"])
    assert max(abs(a - b) for a, b in zip(s["platform_r"], start, strict=True)) < 0.5


def test_bad_arguments_to_the_helpers_are_named():
    with pytest.raises(ValueError, match="unknown build variant 'msan'"):
        harness.build_host("msan")
    with pytest.raises(ValueError, match="non-negative"):
        harness.fuzz(-1, 10)


# ---------------------------------------------------------------- the FMI 3.0 build (fmi3_host)

# FMI 3.0 functions this FMU does not provide, or variable types it has none of: never ok with
# a value reference (the fuzzer calls the typeless String/Binary/Clock ones with none, too).
NEVER_OK_3 = {"fmi3GetNumberOfVariableDependencies", "fmi3GetVariableDependencies",
              "fmi3GetDirectionalDerivative", "fmi3GetAdjointDerivative",
              "fmi3EnterConfigurationMode", "fmi3ExitConfigurationMode",
              "fmi3EvaluateDiscreteStates",
              "fmi3EnterStepMode", "fmi3GetOutputDerivatives", "fmi3ActivateModelPartition",
              "fmi3SetBoolean",  # every Boolean is an output
              *(f"fmi3{io}{kind}" for io in ("Get", "Set")
                for kind in ("Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64",
                             "UInt64", "IntervalDecimal", "IntervalFraction", "ShiftDecimal",
                             "ShiftFraction"))}
NO_STATUS_3 = {"fmi3GetVersion", "fmi3FreeInstance", "fmi3InstantiateScheduledExecution"}


@pytest.fixture(scope="module")
def asan_host3() -> harness.Host:
    return harness.build_host("asan", fmi_version=3)


@pytest.fixture(scope="module")
def fuzz_run3(asan_host3: harness.Host) -> harness.HostRun:
    return harness.fuzz(FUZZ_SEED, FUZZ_CASES, host=asan_host3, timeout=600)


@pytest.mark.slow
def test_fmi3_binary_is_instrumented(asan_host3):
    binary = asan_host3.library.read_bytes()
    assert b"__asan_report" in binary and b"__ubsan_handle" in binary
    assert asan_host3.exe.name == "fmi3_host"


@pytest.mark.slow
def test_fmi3_fuzz_no_crash_every_rejection_answered(fuzz_run3):
    assert not fuzz_run3.crashed, _tail(fuzz_run3)
    assert fuzz_run3.sanitizer_reports == []
    s = fuzz_run3.summary
    assert fuzz_run3.returncode == 0, s["problems"]
    assert s["cases"] == FUZZ_CASES and s["inconsistencies"] == 0
    st = s["status"]
    assert st["warning"] == st["discard"] == st["other"] == 0
    assert s["rejected"] == st["error"] + st["fatal"]
    assert s["rejected_without_message"] == 0
    assert s["rejected"] == s["rejected_with_message"] + s["rejected_unreachable"]
    assert s["rejected_unreachable"] < 0.35 * s["rejected"]


@pytest.mark.slow
def test_fmi3_fuzz_exercises_rejections_and_deep_paths(fuzz_run3):
    s = fuzz_run3.summary
    assert s["calls"] > 50 * FUZZ_CASES
    assert s["must_reject"] > 0.8 * s["rejected"]
    for name, (ok, rejected) in s["functions"].items():
        if name in NO_STATUS_3:
            continue
        assert rejected > 0, f"{name} was never rejected"
        if name in NEVER_OK_3:
            assert ok == 0, f"{name} succeeded although the FMU does not provide it"
        else:
            assert ok > 0, f"{name} never succeeded"
    assert s["inits_ok"] > FUZZ_CASES / 2
    assert s["steps_ok"] > 3 * FUZZ_CASES
    assert s["me_steps_ok"] > 20
    assert s["restores_checked"] > 50
    assert s["unchanged_checked"] > 500
    assert s["dead_handle_calls"] > 100


@pytest.mark.slow
def test_fmi3_registry_freed_foreign_and_null_handles(asan_host3):
    run = harness.run_host(asan_host3, "registry", timeout=120)
    assert not run.crashed and run.sanitizer_reports == [], _tail(run)
    assert run.returncode == 0 and run.summary["failures"] == 0, _tail(run)
    assert run.summary["checks"] > 400


@pytest.mark.slow
@pytest.mark.skipif(not harness.valgrind_available(),
                    reason="valgrind is not installed (.ci/run installs it)")
def test_fmi3_valgrind_memcheck_cosimulation_and_model_exchange():
    run = harness.valgrind(1000, 2, host=harness.build_host("plain", fmi_version=3), timeout=600)
    _memcheck_clean(run, 2 * (100 + 1))  # 100 Co-Simulation reads, 1 Model Exchange run


def test_fmi3_host_refuses_what_it_cannot_do():
    with pytest.raises(ValueError, match="no threads mode"):
        harness.build_host("tsan", fmi_version=3)
    with pytest.raises(ValueError, match="fmi_version must be 2 or 3"):
        harness.build_host("plain", fmi_version=4)
