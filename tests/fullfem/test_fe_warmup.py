"""fullfem.fe.warmup: processes sharing a numba cache split the kernel's parts by file locks.

A part whose lock another process holds is skipped first and waited for last (then loaded); the
other parts are compiled here, in their order. The compiles are replaced by a recorder, and the
"other process" is a second open file description of the same lock file (flock locks conflict
between those even within one process)."""
import threading

import pytest

from fullfem.fe import element
from fullfem.fe import warmup

fcntl = pytest.importorskip("fcntl")


def test_a_part_another_process_holds_is_waited_for_then_loaded(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    calls = []
    monkeypatch.setattr(element, "compile_kernel_part", lambda name: calls.append(name))
    part = list(element.KERNEL_PARTS)[2]                   # one in the middle
    held = open(tmp_path / f"{warmup.LOCK_NAME}.{part}", "a")
    fcntl.flock(held, fcntl.LOCK_EX)
    release = threading.Timer(0.3, held.close)             # the other process finishes its compile
    release.start()
    mine = warmup.compile_kernel_parts()
    release.join()
    others = [n for n in element.KERNEL_PARTS if n != part]
    assert mine == others
    assert calls == others + [part]                        # its part loaded after its lock was free


def test_alone_every_part_is_compiled_here_in_order(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    calls = []
    monkeypatch.setattr(element, "compile_kernel_part", lambda name: calls.append(name))
    assert warmup.compile_kernel_parts() == list(element.KERNEL_PARTS) == calls


def test_every_part_names_a_kernel_function_and_its_signature():
    for name, sig in element.KERNEL_PARTS.items():
        assert hasattr(element, sig), sig
        assert name == "chunk_loop" or hasattr(getattr(element, name), "compile"), name
