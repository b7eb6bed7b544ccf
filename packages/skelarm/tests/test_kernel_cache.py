"""numba's cache cannot serve a kernel compiled against older callees (`skelarm.kernelcache`)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import skelarm
from skelarm import kernelcache


def test_kernel_files_are_the_files_defining_kernels_in_skelarm_and_its_plugins() -> None:
    files = kernelcache.kernel_files()
    names = {Path(path).as_posix() for path in files}
    kernel = Path(skelarm.__file__).parent
    assert os.path.abspath(kernel / "compiled.py") in files
    assert os.path.abspath(kernel / "batched.py") in files
    assert any(name.endswith("skelarm_ctrl_classic/laws.py") for name in names)
    assert any(name.endswith("skelarm_ctrl_mpc/solver.py") for name in names)
    # Kernels marked as `@lazyjit.kernel` (the batched metrics, which call each other
    # across plugins: a stale caller once crashed on its changed callee).
    assert any(name.endswith("skelarm_ctrl_reaching/metrics.py") for name in names)
    assert any(name.endswith("skelarm_tasks_reaching/metrics.py") for name in names)
    # Files that define no kernel do not invalidate the kernels' caches.
    assert os.path.abspath(kernel / "tomlio.py") not in files
    assert not any("skelarm_gui" in name for name in names)


def test_the_fingerprint_changes_with_any_files_contents_only() -> None:
    files = {"/a/laws.py": b"x = 1\n", "/a/kernels.py": b"y = 2\n"}
    base = kernelcache.fingerprint(files.items())
    assert kernelcache.fingerprint(reversed(list(files.items()))) == base
    assert kernelcache.fingerprint({**files, "/a/kernels.py": b"y = 3\n"}.items()) != base
    assert kernelcache.fingerprint({**files, "/a/more.py": b""}.items()) != base


def test_a_kernels_cache_stamp_carries_the_fingerprint_and_other_code_keeps_numbas() -> None:
    from numba.core import caching

    from skelarm import compiled, lazyjit

    lazyjit.materialize()
    kernelcache.guard()
    ours = caching.InTreeCacheLocator(compiled.no_update.py_func, compiled.__file__)
    other = caching.InTreeCacheLocator(textwrap.dedent, textwrap.__file__)
    stamp = ours.get_source_stamp()
    assert stamp[1] == kernelcache.fingerprint(kernelcache.kernel_files().items())
    assert isinstance(other.get_source_stamp(), bytes)  # numba's own: the file's hash


def test_a_changed_callee_file_recompiles_its_callers_cache(tmp_path: Path) -> None:
    # The failure this guards against, shown with numba's own rule on two files: a
    # caller cached against callee "return 1" keeps returning 1 after the callee's
    # file says 2. With the callee's file fingerprinted into the caller's stamp (what
    # `guard` does for skelarm's kernel files), the caller recompiles and says 2.
    (tmp_path / "callee.py").write_text(
        "import numba\n@numba.njit(cache=True)\ndef g():\n    return 1\n"
    )
    (tmp_path / "caller.py").write_text(
        "import numba\nfrom callee import g\n@numba.njit(cache=True)\ndef f():\n    return g()\n"
    )
    script = textwrap.dedent(
        """
        import os, sys
        from pathlib import Path
        if sys.argv[1] == "guarded":
            from skelarm import kernelcache
            files = {str(p): p.read_bytes() for p in Path(".").resolve().glob("*.py")}
            kernelcache.kernel_files = lambda: files
            kernelcache.guard()
        from caller import f
        print(f())
        """
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path)}

    def run(mode: str) -> str:
        done = subprocess.run(
            [sys.executable, "-c", script, mode],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        return done.stdout.strip()

    for mode in ("plain", "guarded"):
        (tmp_path / "callee.py").write_text(
            "import numba\n@numba.njit(cache=True)\ndef g():\n    return 1\n"
        )
        assert run(mode) == "1"
        (tmp_path / "callee.py").write_text(
            "import numba\n@numba.njit(cache=True)\ndef g():\n    return 2\n"
        )
        assert run(mode) == ("1" if mode == "plain" else "2"), mode
