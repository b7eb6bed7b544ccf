"""Run every fenced shell and Python block of one Markdown file, in order, in one directory.

    python tests/snippets.py REPORT.json [--claims DIR] DOC.md WORKDIR [DOC.md WORKDIR ...]

The test `tests/test_doc_snippets.py` gives each documentation file its own scratch
directory holding copies of ``examples/`` and ``tools/`` (the paths the docs use), so
the blocks of one page build on each other's files as a reader's shell does. One
process runs several files one after the other (the compiled kernels load once) and
writes ``{doc: null or what failed}`` to REPORT.json. With ``--claims DIR`` several
runners share one list of files: each runs the next file no other runner has claimed
(a file created in DIR), so they finish at about the same time whatever each file costs.

What runs:

* ``sh``/``bash``/``shell`` blocks line by line (a trailing ``\\`` joins lines), and the
  ``$ ``-prompt lines of ``console`` blocks, whose other lines are the output the page
  shows: it must be what the command prints (see `output_matches`: a ``…`` line stands
  for lines left out, and the few lines that differ run to run, `VOLATILE`, are
  compared by their label);
* ``python`` blocks, all of one file in one shared namespace, in document order
  (a tutorial's later blocks use the earlier ones' names), each from a source file of
  its own that outlives the run (`block_source`: numba caches what a block compiles);
* nothing else (``text``, ``toml``…), no block that only includes a file
  (``--8<-- "path"``, the site's snippet includes: that file is tested where it
  lives), and no block preceded by a ``<!-- not-run: reason -->`` line: the
  deliberately non-runnable blocks.

How a command line runs, as a user's would with skelarm installed:

* ``uv run [--group G …] CMD`` is ``CMD`` in this environment (no nested ``uv``);
* ``skelarm …``, ``python -m skelarm …``, ``python SCRIPT.py …`` and a headless
  ``skelarm-gui … --save``/``play … --export`` run in this process (the same entry
  points the console scripts call; one process keeps the compiled kernels warm, which
  keeps the whole suite of snippets quick);
* a command that opens a window (other ``skelarm-gui`` lines, the ``tools/`` simulator,
  player and recorder scripts without ``--save``) runs offscreen for `GUI_SECONDS`: still running then
  counts as success, an earlier non-zero exit as a failure. The windows of one block
  run side by side (at most `WINDOWS_AT_ONCE`) with the block's later commands, which
  only read what the windows read; the block ends when each has had its `GUI_SECONDS`
  (a window waits idle most of that time: one after the other they cost minutes). A
  ``console`` line whose output the page shows runs alone;
* ``pip install …`` is skipped (the environment has every distribution; the wheels
  themselves are checked by ``.ci/check-wheels``), and ``pytest`` is not started from
  inside the test suite;
* anything else (pipes, ``&&``, variables, ``cp``…) runs in ``bash -e``.

A command must exit 0, unless its comment says ``(exits N)``; then it must exit N.
"""

from __future__ import annotations

import contextlib
import functools
import glob
import hashlib
import io
import json
import os
import re
import runpy
import shlex
import subprocess
import sys
import tempfile
import time
import traceback
import types
from collections.abc import Iterator
from pathlib import Path
from typing import Any

GUI_SECONDS = 6.0
NO_WINDOW = ("tools/export_config.py",)  # the one script in tools/ that opens no window
WINDOWS_AT_ONCE = 2  # per runner: each window process is busy for a few seconds of its six
SHELL_LANGUAGES = ("sh", "bash", "shell")
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
NOT_RUN = re.compile(r"<!--\s*not-run:\s*(\S[^>]*?)\s*-->\s*$")
EXPECTED_EXIT = re.compile(r"\(exits (\d+)\)")
SHELL_SYNTAX = re.compile(r"[|&;<>$`()]|^\w+=|\s\w+=\S")
# Output lines that differ from run to run (timings, dates): only their label must match.
VOLATILE = re.compile(r"^(wall time|created) ")
ELIDED = "…"
SOURCES = Path(__file__).resolve().parents[1] / ".pytest_cache" / "snippet-sources"
"""Where Python blocks run from (`block_source`): in the checkout, outside git."""


class SnippetError(Exception):
    """A block did not run as written; the message says where and how."""


def blocks(text: str) -> Iterator[tuple[int, str, str, str | None]]:
    """``(line, language, body, not-run reason or None)`` of each fenced block."""
    for match in FENCE.finditer(text):
        line = text.count("\n", 0, match.start()) + 1
        before = text[: match.start()].rstrip("\n").rsplit("\n", 1)[-1]
        reason = NOT_RUN.search(before)
        yield line, match.group(1), match.group(2), reason.group(1) if reason else None


def console_outputs(body: str) -> list[list[str]]:
    """The output lines a ``console`` block shows after each of its commands, in order
    (a continued command's lines are not output)."""
    outputs: list[list[str]] = []
    continued = False
    for line in body.splitlines():
        if line.startswith("$ ") and not continued:
            outputs.append([])
        elif not continued and outputs:
            outputs[-1].append(line)
        continued = line.rstrip().endswith("\\") and (continued or line.startswith("$ "))
    return outputs


def _same_line(shown: str, printed: str) -> bool:
    volatile = VOLATILE.match(shown)
    return printed.startswith(volatile.group(0)) if volatile else shown == printed


def output_matches(shown: list[str], printed: str) -> bool:
    """Whether the output a page shows is what the command printed: every shown line,
    in order, with nothing between them unless the page has a ``…`` line there; blank
    lines and trailing spaces are not compared; output after the last shown line is
    free (a page may stop early), output before the first one is not."""
    wanted = [line.rstrip() for line in shown if line.strip()]
    actual = [line.rstrip() for line in printed.splitlines() if line.strip()]
    segments: list[list[str]] = [[]]
    for line in wanted:
        if line.strip() == ELIDED:
            segments.append([])
        else:
            segments[-1].append(line)
    start = 0
    for index, segment in enumerate(segments):
        if not segment:
            continue
        places = [start] if index == 0 else range(start, len(actual) - len(segment) + 1)
        for at in places:
            window = actual[at : at + len(segment)]
            if len(window) == len(segment) and all(map(_same_line, segment, window)):
                start = at + len(segment)
                break
        else:
            return False
    return True


def command_lines(language: str, body: str) -> Iterator[str]:
    """The commands of a shell or console block, continuation lines joined."""
    lines = body.splitlines()
    if language == "console":
        lines = [line[2:] for line in lines if line.startswith("$ ")]
    pending = ""
    for line in lines:
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        command = (pending + line).strip()
        pending = ""
        if command and not command.startswith("#"):
            yield command


def _strip_uv(words: list[str]) -> list[str]:
    if words[:2] != ["uv", "run"]:
        return words
    words = words[2:]
    while words and words[0].startswith("--"):
        flag = words.pop(0)
        if "=" not in flag and flag in ("--group", "--with", "--extra", "--package", "--project"):
            words.pop(0)
    return words


def _expand(words: list[str], cwd: Path) -> list[str]:
    out: list[str] = []
    for word in words:
        matches = sorted(glob.glob(word, root_dir=cwd)) if any(c in word for c in "*?[") else []
        out.extend(matches or [word])
    return out


@contextlib.contextmanager
def _argv(argv: list[str]) -> Iterator[None]:
    saved = sys.argv
    sys.argv = argv
    try:
        yield
    finally:
        sys.argv = saved


def _in_process(words: list[str]) -> int:
    """Run a console script or script file in this process; returns its exit code."""
    try:
        if words[0] == "skelarm":
            from skelarm.cli import main

            return main(words[1:])
        if words[:3] == ["python", "-m", "skelarm"]:
            from skelarm.cli import main

            return main(words[3:])
        if words[0] == "skelarm-gui":
            from skelarm_gui.cli import main as gui_main

            return gui_main(words[1:])
        if words[0] == "python" and words[1].endswith(".py"):
            with _argv(words[1:]):
                runpy.run_path(words[1], run_name="__main__")
            return 0
    except SystemExit as exc:
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    raise AssertionError(words)


def _opens_window(words: list[str]) -> bool:
    if "--save" in words or "--export" in words or "--help" in words or "--version" in words:
        return False
    if words[0] == "skelarm-gui" or words[:2] == ["skelarm", "gui"]:
        return True
    return (
        len(words) > 1
        and words[0] == "python"
        and words[1].startswith("tools/")
        and words[1] not in NO_WINDOW
    )


SHELL_PRELUDE = r"""
uv() {
    [ "$1" = run ] || { echo "snippets: only 'uv run' is supported here" >&2; return 2; }
    shift
    while [ "${1#--}" != "$1" ]; do
        case "$1" in --group|--with|--extra|--package|--project) shift 2 ;; *) shift ;; esac
    done
    "$@"
}
pip() { [ "$1" = install ] && { echo "snippets: pip install skipped"; return 0; }; command pip "$@"; }
"""


def run_command(command: str, cwd: Path) -> tuple[int, str]:
    """Run one command line; returns its exit code and what it printed."""
    code_part = re.sub(r"\s+#.*$", "", command)
    words = shlex.split(code_part) if not SHELL_SYNTAX.search(code_part) else None
    if words is not None:
        words = _expand(_strip_uv(words), cwd)
        if not words:
            return 0, ""
        if words[0] == "pip" or words[:3] == ["python", "-m", "pip"]:
            return 0, "(pip install skipped: every distribution is installed here)"
        if words[0] == "pytest":
            return 0, "(pytest is not started from inside the test suite)"
        if _opens_window(words):
            return _run_window(words, cwd)
        if words[0] in ("skelarm", "skelarm-gui") or (
            words[0] == "python"
            and len(words) > 1
            and (words[1].endswith(".py") or words[1] == "-m")
        ):
            if words[0] == "python" and words[1] == "-m" and words[2:3] != ["skelarm"]:
                words = [sys.executable, *words[1:]]
            else:
                out = io.StringIO()
                with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
                    code = _in_process(words)
                return code, out.getvalue()
        return _subprocess(["bash", "-c", shlex.join(words)], cwd)
    return _subprocess(["bash", "-e", "-o", "pipefail", "-c", SHELL_PRELUDE + command], cwd)


def _environment() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["QT_QPA_PLATFORM"] = "offscreen"
    return env


def _subprocess(argv: list[str], cwd: Path) -> tuple[int, str]:
    result = subprocess.run(
        argv, cwd=cwd, env=_environment(), capture_output=True, text=True, timeout=600, check=False
    )
    return result.returncode, result.stdout + result.stderr


def _window_argv(words: list[str]) -> list[str]:
    if words[0] == "python":
        return [sys.executable, *words[1:]]
    if words[0] == "skelarm-gui":
        return [sys.executable, "-m", "skelarm_gui.cli", *words[1:]]
    return [sys.executable, "-m", "skelarm", *words[1:]]


class Window:
    """A command that opens a window, started in the background: `finish` waits until
    it has run for `GUI_SECONDS` (then stops it: success) or has exited before."""

    def __init__(self, words: list[str], cwd: Path) -> None:
        # Closed by finish or stop; a file, not a pipe, so a chatty window never blocks.
        self.output = tempfile.TemporaryFile(mode="w+", encoding="utf-8")  # noqa: SIM115
        self.started = time.monotonic()
        self.process = subprocess.Popen(
            _window_argv(words),
            cwd=cwd,
            env=_environment(),
            stdout=self.output,
            stderr=subprocess.STDOUT,
            text=True,
        )

    def finish(self) -> tuple[int, str]:
        """Its exit code and output, or 0 when it was still running after `GUI_SECONDS`."""
        left = self.started + GUI_SECONDS - time.monotonic()
        try:
            code = self.process.wait(timeout=max(left, 0.0))
        except subprocess.TimeoutExpired:
            self.stop()
            return 0, f"(window open after {GUI_SECONDS} s: ok)"
        self.output.seek(0)
        printed = self.output.read()
        self.output.close()
        return code, printed

    def stop(self) -> None:
        """Kill it now (and wait for it: no process outlives its document)."""
        self.process.kill()
        self.process.wait()
        self.output.close()


def _run_window(words: list[str], cwd: Path) -> tuple[int, str]:
    return Window(words, cwd).finish()


def _window_words(command: str, cwd: Path) -> list[str] | None:
    """The words of ``command`` when it is one that opens a window (else None)."""
    code_part = re.sub(r"\s+#.*$", "", command)
    if SHELL_SYNTAX.search(code_part):
        return None
    words = _expand(_strip_uv(shlex.split(code_part)), cwd)
    return words if words and _opens_window(words) else None


def run_document(doc: Path, workdir: Path) -> list[str]:
    """Run every block of ``doc`` in ``workdir``; returns one line per block run."""
    windows: list[tuple[Window, str, str, int]] = []  # (window, where, command, exit wanted)
    try:
        return _run_blocks(doc, workdir, windows)
    finally:
        for window, *_ in windows:
            window.stop()


def _finish_windows(windows: list[tuple[Window, str, str, int]], keep: int) -> list[str]:
    """Finish the oldest windows until at most ``keep`` run; one report line each."""
    report = []
    while len(windows) > keep:
        window, where, command, want = windows.pop(0)
        code, output = window.finish()
        if code != want:
            raise SnippetError(f"{where}: `{command}` exited {code} (expected {want}):\n{output}")
        report.append(f"{where}: `{command}` ok")
    return report


def _run_blocks(doc: Path, workdir: Path, windows: list[tuple[Window, str, str, int]]) -> list[str]:
    os.chdir(workdir)
    os.environ["QT_QPA_PLATFORM"] = "offscreen"  # Python blocks that draw need no display
    os.environ["COLUMNS"] = "80"  # --help output wraps as on the page, whatever the terminal
    namespace = block_namespace()
    report = []
    for line, language, body, reason in blocks(doc.read_text(encoding="utf-8")):
        where = f"{doc.name}:{line}"
        if reason is not None:
            report.append(f"{where}: not run ({reason})")
            continue
        if body.strip() and all(s.startswith("--8<--") for s in body.strip().splitlines()):
            report.append(f"{where}: includes {body.strip()}")
            continue
        if language == "python":
            source = block_source(doc, line, body)
            try:
                exec(compile(body, str(source), "exec"), namespace)
            except Exception:
                raise SnippetError(
                    f"{where}: the Python block raised\n{traceback.format_exc()}"
                ) from None
            report.append(f"{where}: python ok")
        elif language in (*SHELL_LANGUAGES, "console"):
            shown = console_outputs(body) if language == "console" else None
            for index, command in enumerate(command_lines(language, body)):
                expected = EXPECTED_EXIT.search(command)
                want = int(expected.group(1)) if expected else 0
                window = _window_words(command, workdir)
                if window is not None and not (shown and any(s.strip() for s in shown[index])):
                    report += _finish_windows(windows, WINDOWS_AT_ONCE - 1)
                    windows.append((Window(window, workdir), where, command, want))
                    continue
                code, output = run_command(command, workdir)
                if code != want:
                    raise SnippetError(
                        f"{where}: `{command}` exited {code} (expected {want}):\n{output}"
                    )
                if shown is not None and not output_matches(shown[index], output):
                    page = "\n".join(shown[index])
                    raise SnippetError(
                        f"{where}: `{command}` printed other output than the page shows.\n"
                        f"The page:\n{page}\nThe command:\n{output}"
                    )
                report.append(f"{where}: `{command}` ok")
            report += _finish_windows(windows, 0)  # a block's windows end with it
    return report


def block_namespace() -> dict[str, Any]:
    """A fresh namespace for one file's Python blocks: that of a module ``__snippet__``,
    registered in ``sys.modules`` — numba's cache records a compiled function's module
    by name, and loading it in another process imports that name."""
    module = types.ModuleType("__snippet__")
    sys.modules[module.__name__] = module
    return module.__dict__


@functools.cache
def _kernels_fingerprint() -> str:
    from skelarm.kernelcache import fingerprint, kernel_files

    return fingerprint(kernel_files().items())


def block_source(doc: Path, line: int, body: str) -> Path:
    """The source file a Python block runs from: a real file, so tracebacks show its
    lines and numba's on-disk cache (``njit(cache=True)`` in a block) has a file to sit
    by. It lives in `SOURCES`, named by the block and a digest of its text and of every
    kernel file (`skelarm.kernelcache`), and is written only when missing: the next run
    of an unchanged block loads what it compiled, and a changed block, or a changed
    kernel it calls, is a new file that compiles afresh (the README's compiled MPC loop
    links the whole solver: about 30 s, once per checkout instead of every run)."""
    digest = hashlib.sha256(f"{body}\0{_kernels_fingerprint()}".encode()).hexdigest()[:16]
    try:
        name = doc.resolve().relative_to(SOURCES.parents[1]).with_suffix("").as_posix()
    except ValueError:  # a file outside the checkout
        name = doc.stem
    name = f"{name.replace('/', '__')}_line{line}"
    source = SOURCES / f"{name}_{digest}.py"
    if not source.exists():
        SOURCES.mkdir(parents=True, exist_ok=True)
        for stale in SOURCES.glob(f"{glob.escape(name)}_*.py"):  # and what numba cached of it
            for path in [stale, *(SOURCES / "__pycache__").glob(f"{glob.escape(stale.stem)}.*")]:
                path.unlink(missing_ok=True)
        temporary = source.with_suffix(f".{os.getpid()}.tmp")
        temporary.write_text(body, encoding="utf-8")
        os.replace(temporary, source)  # a runner reading it never sees half a file
    return source


def _claim(claims: Path | None, index: int) -> bool:
    """Whether this runner takes file ``index`` (always, without a claims directory)."""
    if claims is None:
        return True
    try:
        os.close(os.open(claims / str(index), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


def main(argv: list[str]) -> int:
    report_path = Path(argv[0]).resolve()
    rest = argv[1:]
    claims = None
    if rest[:1] == ["--claims"]:
        claims, rest = Path(rest[1]).resolve(), rest[2:]
    pairs = [Path(arg).resolve() for arg in rest]  # before any block changes directory
    results: dict[str, str | None] = {}
    for index, (doc, workdir) in enumerate(zip(pairs[::2], pairs[1::2], strict=True)):
        if not _claim(claims, index):
            continue
        try:
            for line in run_document(doc, workdir):
                print(line, flush=True)
            results[str(doc)] = None
        except SnippetError as exc:
            results[str(doc)] = str(exc)
        except BaseException:  # a block that exits the interpreter or worse: report it
            results[str(doc)] = f"{doc.name}: {traceback.format_exc()}"
    report_path.write_text(json.dumps(results, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
