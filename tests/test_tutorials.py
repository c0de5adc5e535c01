"""The tutorials' commands run as written, so they cannot rot.

Each page of ``docs/tutorials/`` is read as a script (the conventions, also stated in
``docs/tutorials/index.md``):

- a ``console`` block: its lines that start with ``$ `` are shell commands (bash, a trailing
  ``\\`` continues a line), run in order; the other lines are output and not checked;
- a ``python`` block: run in one namespace per page, in the page's order;
- MyST comment lines right before a block say more about it: ``% tutorial: file NAME`` writes
  the block to NAME instead of running it (a file the reader saves), ``% tutorial: creates
  PATH ...`` asserts those paths exist after the block, ``% tutorial: skip REASON`` leaves it
  out (a server that runs until stopped);
- the examples the pages include (``docs/tutorials/examples/``) are copied into the page's
  folder, where the reader is told to save them.

Every page runs in its own temporary folder; a ``cablecam`` command runs this checkout's
``analysis.cli.main`` (in this process when it is a plain command line, else in bash with a
``cablecam`` on the PATH that runs ``python -m analysis.cli``). The Dask page's scheduler
address, :data:`SCHEDULER`, is replaced by the address of a LocalCluster this test starts; the
third-party page needs the Reference FMUs (``$CABLECAM_THIRD_PARTY_FMUS``) and skips without
them.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests.reference_corpus import corpus_dir

ROOT = Path(__file__).resolve().parents[1]
PAGES = ROOT / "docs" / "tutorials"
EXAMPLES = PAGES / "examples"
RUN = ("own-controller", "third-party-fmus", "observer-design", "dask-sweeps")
SCHEDULER = "tcp://127.0.0.1:8786"
"""The address the Dask page writes for a scheduler; the test puts its LocalCluster's there."""

LANGUAGES = {"console", "python", "toml", "text", "json"}
"""The fences a tutorial may use: commands and code (run), files and output (not run)."""

MARKERS = {"file", "creates", "skip"}
"""What a ``% tutorial:`` comment above a block may say."""

CODE_DIRECTIVES = {"{code-block}", "{code}", "{code-cell}", "{sourcecode}"}
"""Directives that show code the test would not see: a tutorial uses plain fences instead."""

_FENCE = re.compile(r"^(`{3,})(\S*)[ \t]*([^\n]*)\n(.*?)^\1[ \t]*$", re.M | re.S)
_MARKER = re.compile(r"^%\s*tutorial:\s*(\w+)\s*(.*)$")


@dataclass
class Block:
    """One fenced block of a page and what its markers say about it."""

    language: str
    header: str
    text: str
    line: int
    markers: dict[str, str] = field(default_factory=dict)


def blocks(page: Path) -> list[Block]:
    """The fenced blocks of a page with the ``% tutorial:`` markers just above each."""
    source = page.read_text()
    found = []
    for match in _FENCE.finditer(source):
        before = source[:match.start()].splitlines()
        markers = {}
        while before and (m := _MARKER.match(before[-1].strip())):
            markers[m.group(1)] = m.group(2).strip()
            before.pop()
        line = source.count("\n", 0, match.start()) + 1
        found.append(Block(match.group(2), match.group(3).strip(), match.group(4), line, markers))
    return found


def commands(text: str) -> list[str]:
    """The shell commands of a console block (``$ `` lines, ``\\`` continuations joined)."""
    out: list[str] = []
    lines = iter(text.splitlines())
    for line in lines:
        if not line.startswith("$ "):
            continue
        command = line[2:]
        while command.endswith("\\"):
            command = command[:-1] + " " + next(lines).strip()
        out.append(command)
    return out


def _shell_env(where: Path) -> dict[str, str]:
    """The page's environment: ``cablecam`` is this checkout, run by this Python."""
    bin_dir = where / ".bin"
    bin_dir.mkdir()
    wrapper = bin_dir / "cablecam"
    wrapper.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m analysis.cli "$@"\n')
    wrapper.chmod(0o755)
    env = dict(os.environ)
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    env["MPLBACKEND"] = "Agg"
    return env


def cablecam_words(command: str) -> list[str] | None:
    """The arguments of a plain ``cablecam ...`` command line (quotes removed), or None when it
    needs a shell: another program, a pipe, a redirection, a variable."""
    lexer = shlex.shlex(command, posix=True, punctuation_chars=True)
    lexer.whitespace_split = True
    words = list(lexer)
    if "$" in command or not words or words[0] != "cablecam" or any(
            w and set(w) <= set("|&;<>()") for w in words):
        return None
    return words[1:]


def run_command(command: str, where: Path, env: dict[str, str]) -> tuple[int, str]:
    """Run one command line of a page in ``where``: its exit status and output. A plain
    ``cablecam`` command runs in this process (``analysis.cli.main``, what the console script
    calls: the seconds of a fresh interpreter's imports, per command, are most of a short
    run's), anything else in bash with ``cablecam`` on the PATH, ``-e -o pipefail``: a
    command that fails inside a pipe (``cablecam ... | head``) fails the line."""
    from analysis.cli import main

    words = cablecam_words(command)
    if words is None:
        proc = subprocess.run(["/bin/bash", "-e", "-o", "pipefail", "-c", command], cwd=where,
                              env=env, capture_output=True, text=True, timeout=300)
        return proc.returncode, proc.stdout + proc.stderr
    out, path = io.StringIO(), list(sys.path)
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        try:
            code = main(words)
        except SystemExit as exc:  # --help, --version
            code = exc.code if isinstance(exc.code, int) else 1
        finally:
            sys.path[:] = path  # main adds the working folder, for plug-ins by module name
    return code, out.getvalue()


def run_page(name: str, where: Path, substitute: dict[str, str] | None = None) -> None:
    """Run every block of ``docs/tutorials/<name>.md`` in ``where``, in order."""
    substitute = substitute or {}
    page = PAGES / f"{name}.md"
    for example in EXAMPLES.glob("*.py"):
        shutil.copy(example, where / example.name)
    env = _shell_env(where)
    namespace: dict[str, object] = {"__name__": f"tutorial_{name.replace('-', '_')}"}
    with contextlib.chdir(where):  # the reader's working folder, for the in-process commands too
        for block in blocks(page):
            _run_block(block, page, where, env, namespace, substitute)


def _run_block(block: Block, page: Path, where: Path, env: dict[str, str],
               namespace: dict[str, object], substitute: dict[str, str]) -> None:
    """Run one block of ``page`` (see the module docstring) and check what it says it writes."""
    if "skip" in block.markers:
        return
    text = block.text
    for old, new in substitute.items():
        text = text.replace(old, new)
    at = f"{page.name}, block at line {block.line}"
    if "file" in block.markers:
        (where / block.markers["file"]).write_text(text)
    elif block.language == "console":
        for command in commands(text):
            code, output = run_command(command, where, env)
            assert code == 0, f"{at}: `{command}` exited {code}\n{output[-4000:]}"
    elif block.language == "python":
        exec(compile(text, at, "exec"), namespace)  # the page's own code, as a reader runs it
    else:
        return  # a file shown, not saved; output
    said = block.markers.get("creates", "").split()
    missing = [p for p in said if not (where / p).exists()]
    assert not missing, f"{at}: the page says it writes {missing}, which are not there"


@pytest.mark.parametrize("page", sorted(PAGES.glob("*.md")), ids=lambda p: p.stem)
def test_every_block_is_run_or_says_why_not(page):
    """A command a reader is told to type is in a tested block: no fence without a language or
    with a shell language the test does not run, a skip always gives its reason, and every
    console block has a command."""
    for block in blocks(page):
        where = f"{page.name}:{block.line}"
        if block.language == "{literalinclude}":  # an example the page shows in full
            included = page.parent / block.header
            assert included.is_file() and included.parent == EXAMPLES, (
                f"{where}: includes {block.header}, which is not a file of {EXAMPLES}")
            continue
        if block.language.startswith("{") and block.language not in CODE_DIRECTIVES:
            continue  # a toctree, a note: text, no commands
        assert block.language in LANGUAGES, (
            f"{where}: fence language {block.language!r}; use one of {sorted(LANGUAGES)} "
            "(console with '$ ' lines for commands)")
        unknown = sorted(set(block.markers) - MARKERS)
        assert not unknown, f"{where}: unknown marker(s) {unknown}; use {sorted(MARKERS)}"
        if "skip" in block.markers:
            assert block.markers["skip"], f"{where}: a skipped block must say why"
        elif block.language == "console":
            assert commands(block.text), f"{where}: a console block without a '$ ' command"
    if page.stem != "index":
        assert page.stem in RUN, f"{page.name} is not run by this test: add it to RUN"


@pytest.mark.parametrize("line", ["false | cat", "false; true",
                                  "cablecam no-such-command 2>&1 | tail -1"])
def test_a_line_that_fails_anywhere_fails(line, tmp_path):
    assert run_command(line, tmp_path, _shell_env(tmp_path))[0] != 0


def test_the_index_lists_every_tutorial():
    index = (PAGES / "index.md").read_text()
    assert all(f"\n{name}\n" in index for name in RUN)


@pytest.mark.slow
def test_own_controller(tmp_path):
    try:
        run_page("own-controller", tmp_path)
    finally:
        _forget_fmus(f"{tmp_path / 'gravity_pd.py'}:GravityPD")


def _forget_fmus(spec: str) -> None:
    """Remove the plug-in's FMU the page built in the shared build folder: loaded from a
    temporary folder, it has a new name at every run, so nothing would ever reuse it."""
    import fmus
    from cosim.control.element import load_element
    from cosim.loop.element_fmu import fmu_identifier

    try:
        cls = load_element(spec)
    except ValueError:  # the page failed before it saved the plug-in
        return
    for path in fmus.build_dir().rglob(f"{fmu_identifier(cls)}.fmu*"):  # and its .sha256
        path.unlink()


@pytest.mark.slow
def test_observer_design(tmp_path):
    run_page("observer-design", tmp_path)


@pytest.mark.slow
def test_third_party_fmus(tmp_path, monkeypatch):
    monkeypatch.setenv("CABLECAM_THIRD_PARTY_FMUS", str(corpus_dir()))  # skips without it
    run_page("third-party-fmus", tmp_path)


@pytest.mark.slow
def test_dask_sweeps(tmp_path):
    """The page's scheduler is a LocalCluster of two forked workers, started as cablecam's own
    (``analysis.study.sweep``): the plant FMU built and the case code imported first."""
    import dask
    from dask.distributed import LocalCluster

    from analysis.study.sweep import prepare_loop

    assert SCHEDULER in (PAGES / "dask-sweeps.md").read_text()  # else nothing is replaced
    prepare_loop()
    with dask.config.set({"distributed.worker.multiprocessing-method": "fork"}), LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        run_page("dask-sweeps", tmp_path, {SCHEDULER: cluster.scheduler_address})
