# SPDX-License-Identifier: MIT
"""The real mpremote (PyPI 1.29) against a VirtualBoard: every command issue 3 lists.

One board for the whole module (start-up cost); every mpremote call has its own timeout.
"""

import hashlib
import os
import pty
import select
import subprocess
import time

import pytest

from test_vboard_common import MPREMOTE, TIMINGS, make_board, mp

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("vb_mp")
    flash = tmp / "flash"
    flash.mkdir()
    # boot.py leaves a trace in the flash: one "b" per boot
    (flash / "boot.py").write_text("f = open('/boots.txt', 'a')\nf.write('b')\nf.close()\n")
    b = make_board(flash, tmp, link=tmp / "ttyVB")
    b.start()
    yield b
    b.stop()
    if TIMINGS:
        ts = sorted(t for _, t in TIMINGS)
        print("\nmpremote commands: %d, median %.2f s, max %.2f s" % (len(ts), ts[len(ts) // 2], ts[-1]))


def test_connect_exec_eval(board):
    assert mp(board.device, "exec", "print(6*7)").stdout.strip() == "42"
    assert mp(board.device, "eval", "1 + 2").stdout.strip() == "3"
    # the board's own MicroPython, and boot.py ran in the VM mpremote talks to
    out = mp(board.device, "exec", "import sys; print(sys.implementation.name, len(open('boots.txt').read()) > 0)")
    assert out.stdout.strip() == "micropython True"


def test_connect_through_link(board):
    # through a symlink pyserial/mpremote poll instead of blocking: must work the same
    assert mp(str(board.link), "eval", "'x' * 3").stdout.strip() == "xxx"


def test_exec_output_is_crlf_like_a_board(board):
    out = subprocess.run(
        [MPREMOTE, "connect", board.device, "exec", "print('a'); print('b')"], capture_output=True, timeout=30
    ).stdout
    assert out == b"a\r\nb\r\n"


def test_run_host_script(board, tmp_path):
    script = tmp_path / "hello.py"
    script.write_text("import os\nfor i in range(3):\n    print('line', i)\nprint(sorted(os.listdir('/')))\n")
    out = mp(board.device, "run", str(script)).stdout
    assert "line 0\nline 1\nline 2\n" in out  # (text mode: \r\n read as \n)
    assert "'boots.txt'" in out


def test_traceback_reads_like_micropython(board, tmp_path):
    script = tmp_path / "bad.py"
    script.write_text("def f():\n    return undefined_name\n\nf()\n")
    p = mp(board.device, "run", str(script), check=False)
    assert p.returncode == 1
    text = p.stdout + p.stderr
    assert "Traceback (most recent call last):" in text
    assert 'File "<stdin>", line 2, in f' in text
    # MicroPython's wording, not CPython's ("is not defined")
    assert "NameError: name 'undefined_name' isn't defined" in text


def test_fs_both_directions_binary_and_large(board, tmp_path):
    flash = board.flash_dir
    data = bytes(range(256)) * 24 + os.urandom(1000)  # 7144 bytes: > 4 KB, every byte value
    src = tmp_path / "blob.bin"
    src.write_bytes(data)
    mp(board.device, "fs", "mkdir", ":data")
    mp(board.device, "fs", "cp", str(src), ":data/blob.bin")
    assert (flash / "data" / "blob.bin").read_bytes() == data  # host -> board
    back = tmp_path / "back.bin"
    mp(board.device, "fs", "cp", ":data/blob.bin", str(back))
    assert back.read_bytes() == data  # board -> host
    sha = mp(board.device, "fs", "sha256sum", ":data/blob.bin").stdout
    assert hashlib.sha256(data).hexdigest() in sha
    (tmp_path / "t.txt").write_text("hello board\n")
    mp(board.device, "fs", "cp", str(tmp_path / "t.txt"), ":data/t.txt")
    assert mp(board.device, "fs", "cat", ":data/t.txt").stdout == "hello board\n"
    ls = mp(board.device, "fs", "ls", ":data").stdout
    assert "blob.bin" in ls and "t.txt" in ls
    assert "%d blob.bin" % len(data) in ls and "12 t.txt" in ls  # sizes, as littlefs/FAT list them
    tree = mp(board.device, "fs", "tree").stdout
    assert "data" in tree and "blob.bin" in tree and "boot.py" in tree
    mp(board.device, "fs", "rm", ":data/t.txt")
    assert not (flash / "data" / "t.txt").exists()
    mp(board.device, "fs", "rm", "-r", ":data")
    assert not (flash / "data").exists()


def test_fs_cp_recursive_host_dir(board, tmp_path):
    d = tmp_path / "pkg"
    (d / "sub").mkdir(parents=True)
    (d / "a.py").write_text("A = 1\n")
    (d / "sub" / "b.py").write_text("B = 2\n")
    mp(board.device, "fs", "cp", "-r", str(d), ":")
    assert (board.flash_dir / "pkg" / "sub" / "b.py").read_text() == "B = 2\n"
    out = tmp_path / "out"
    out.mkdir()
    mp(board.device, "fs", "cp", "-r", ":pkg", str(out))
    assert (out / "pkg" / "a.py").read_text() == "A = 1\n"
    mp(board.device, "fs", "rm", "-r", ":pkg")


def test_fs_missing_file_error(board, tmp_path):
    # mpremote recognises the board's "OSError: [Errno 2] ENOENT" and says so
    p = mp(board.device, "fs", "cat", ":no_such_file.txt", check=False)
    assert p.returncode != 0
    assert "No such file or directory" in (p.stdout + p.stderr)


def test_paths_outside_flash_unreachable(board, tmp_path):
    # a file right next to the flash folder: ".." from the root must not reach it
    beside = board.flash_dir.parent / "beside.txt"
    beside.write_text("host only")
    secret = tmp_path / "secret.txt"
    secret.write_text("host only")
    code = (
        "import os\n"
        "for p in (%r, '/etc/passwd', '../beside.txt', '/../beside.txt', 'x/../../beside.txt'):\n"
        "    try:\n"
        "        open(p).read(); print('READ', p)\n"
        "    except OSError as e:\n"
        "        print('ERR', e.errno)\n"
        "print(sorted(os.listdir('/..')), sorted(os.listdir('..')))\n"
    ) % str(secret)
    out = mp(board.device, "exec", code).stdout
    assert "READ" not in out
    assert out.count("ERR 2") == 5
    # ".." at the root is the root: the flash folder's own files, not its parent's
    files = sorted(os.listdir(board.flash_dir))
    assert out.strip().splitlines()[-1] == "%r %r" % (files, files)
    p = mp(board.device, "fs", "cp", ":/etc/passwd", str(tmp_path / "pw"), check=False)
    assert p.returncode != 0 and not (tmp_path / "pw").exists()
    p = mp(board.device, "fs", "cp", ":../beside.txt", str(tmp_path / "b"), check=False)
    assert p.returncode != 0 and not (tmp_path / "b").exists()
    # writing "above" the root lands inside the flash folder, nowhere else
    mp(board.device, "exec", "open('../../escape.txt', 'w').write('x')")
    assert (board.flash_dir / "escape.txt").exists()
    assert not (board.flash_dir.parent / "escape.txt").exists()
    (board.flash_dir / "escape.txt").unlink()


def test_root_lists_only_the_flash_files(board):
    # a board's "/" holds its files only: nothing of the simulator may show up in ls/tree
    out = mp(board.device, "exec", "import os; print(sorted(os.listdir('/')))").stdout
    assert out.strip() == repr(sorted(os.listdir(board.flash_dir)))


def test_resume_keeps_state_soft_reset_clears_it(board):
    mp(board.device, "exec", "keep_me = 1234")
    # without resume every mpremote session soft-resets first: the global is gone
    assert (
        "NameError"
        in mp(board.device, "exec", "print(keep_me)", check=False).stdout
        + mp(board.device, "exec", "print(keep_me)", check=False).stderr
    )
    mp(board.device, "exec", "keep_me = 5678")
    assert mp(board.device, "resume", "exec", "print(keep_me)").stdout.strip() == "5678"
    mp(board.device, "resume", "soft-reset")
    p = mp(board.device, "resume", "exec", "print(keep_me)", check=False)
    assert "NameError" in p.stdout + p.stderr


def _boots(board):
    return len((board.flash_dir / "boots.txt").read_text())


def test_soft_reset_restarts_vm(board):
    boots = board.boots
    nboot = _boots(board)
    mp(board.device, "soft-reset")
    assert board.boots > boots  # the unix VM exits on soft reset; the supervisor started a new one
    assert _boots(board) > nboot


def test_reset_is_power_up(board):
    pid = board.vm_pid
    boots = board.boots
    nboot = _boots(board)
    mp(board.device, "reset")
    deadline = time.monotonic() + 10
    while (board.vm_pid in (None, pid)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert board.vm_pid not in (None, pid) and board.boots > boots
    assert board.crashes == 0
    assert _boots(board) > nboot


def test_repl_through_a_pty(board):
    """Drive ``mpremote repl`` as a user would: type an expression, read the result, Ctrl-] to exit."""
    m, s = pty.openpty()
    t0 = time.monotonic()
    p = subprocess.Popen(
        [MPREMOTE, "connect", board.device, "repl"], stdin=s, stdout=s, stderr=s, close_fds=True, start_new_session=True
    )
    os.close(s)
    buf = b""

    def until(pat, timeout=10):
        nonlocal buf
        end = time.monotonic() + timeout
        while pat not in buf and time.monotonic() < end:
            r, _, _ = select.select([m], [], [], 0.1)
            if r:
                try:
                    buf += os.read(m, 4096)
                except OSError:
                    break
        assert pat in buf, (pat, buf[-500:])

    try:
        until(b"Use Ctrl-] or Ctrl-x to exit this shell")
        os.write(m, b"\r")
        until(b">>> ")
        os.write(m, b"1234 * 5\r")
        until(b"6170")
        os.write(m, b"x = [i*i for i in range(5)]\rx\r")
        until(b"[0, 1, 4, 9, 16]")
        os.write(m, b"\x1d")  # Ctrl-]
        assert p.wait(timeout=10) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)
        os.close(m)
    TIMINGS.append(("repl (interactive)", time.monotonic() - t0))


def test_mount_local_dir_binary_safe(board, tmp_path):
    """``mpremote mount``: the board works on a host folder through mpremote's binary protocol (lengths
    like 10 = 0x0a must pass the relay untouched)."""
    (tmp_path / "in.bin").write_bytes(b"\n\r\n\x00\x0a" * 50)
    code = (
        "f = open('/remote/ten.txt', 'w'); f.write('0123456789'); f.close()\n"
        "d = open('/remote/in.bin', 'rb').read(); print(len(d), d.count(b'\\n'))\n"
        "f = open('/remote/out.bin', 'wb'); f.write(bytes(range(256))); f.close()\n"
    )
    out = mp(board.device, "mount", str(tmp_path), "exec", code, timeout=30).stdout
    assert "250 150" in out
    assert (tmp_path / "ten.txt").read_bytes() == b"0123456789"
    assert (tmp_path / "out.bin").read_bytes() == bytes(range(256))
    # and the board is its usual self afterwards (soft reset unmounts, output fixed up again)
    assert mp(board.device, "exec", "print('a')").stdout == "a\n"
