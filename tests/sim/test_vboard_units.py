# SPDX-License-Identifier: MIT
"""Unit checks of the virtual board's output fix-ups, fed in awkward chunkings (no VM, no pty)."""

import os
import random

from softhand_sim.vboard import RAW_BANNER, VirtualBoard


def _board(tmp_path):
    return VirtualBoard(tmp_path, hide_frames_from=["/x/vm"], log=open("/dev/null", "w"))


def _feed(b, data, rng):
    i = 0
    while i < len(data):
        n = rng.randint(1, 7)
        b._vm_output(data[i : i + n])
        i += n
    b._flush_carry()
    return bytes(b._out)


def test_lone_lf_becomes_crlf_across_chunks(tmp_path):
    rng = random.Random(1)
    for _ in range(50):
        b = _board(tmp_path)
        out = _feed(b, b"a\nb\r\nc\r\n\nd\n\r\n", rng)
        assert out == b"a\r\nb\r\nc\r\n\r\nd\r\n\r\n"


def test_vm_frames_hidden_user_frames_kept_across_chunks(tmp_path):
    tb = (
        b"Traceback (most recent call last):\n"
        b'  File "/x/vm/simvm_boot.py", line 68, in _run\n'
        b'  File "main.py", line 3, in <module>\n'
        b'  File "/x/vm/machine.py", line 9, in value\n'
        b"ValueError: bad\n"
    )
    rng = random.Random(2)
    for _ in range(50):
        b = _board(tmp_path)
        out = _feed(b, tb, rng)
        assert out == (
            b'Traceback (most recent call last):\r\n  File "main.py", line 3, in <module>\r\nValueError: bad\r\n'
        )


def test_partial_line_is_not_held_forever(tmp_path):
    b = _board(tmp_path)
    b._vm_output(b"x\n  ")  # could be the start of a frame line
    assert bytes(b._out) == b"x\r\n"
    b._flush_carry()  # what the relay does once output goes quiet
    assert bytes(b._out) == b"x\r\n  "


def test_repl_mode_tracked_across_chunks(tmp_path):
    rng = random.Random(3)
    b = _board(tmp_path)
    _feed(b, b"\r\n>>> \r\n" + RAW_BANNER + b">", rng)
    assert b.mode == "raw"
    _feed(b, b'OK\x04\x04>\r\nMicroPython x on y; linux\r\nType "help()" for more information.\r\n>>> ', rng)
    assert b.mode == "friendly"


def test_raw_paste_ack_passes_end_marks_wait_for_the_prompt(tmp_path):
    b = _board(tmp_path)
    b._vm_output(b"\x04")  # raw-paste end-of-data ack: mpremote waits on it, never held
    assert bytes(b._out) == b"\x04"
    b._vm_output(b"42\n\x04\x04")  # the exec's end marks: held until the prompt follows...
    assert bytes(b._out) == b"\x0442\r\n"
    b._vm_output(b">")
    assert bytes(b._out) == b"\x0442\r\n\x04\x04>"
    b._vm_output(b"\x04\x04\x04")  # ack + end marks in one read: the ack goes out at once
    assert bytes(b._out).endswith(b">\x04")


def test_flash_mount_on_the_vm_confines_renames_and_lists_sizes(tmp_path):
    """vm/simvm_flashfs.FlashVfs on the real VM, started outside the flash folder (cwd /)."""
    from vmrun import SIMVM, run_vm

    flash = tmp_path / "flash"
    (flash / "d").mkdir(parents=True)
    (flash / "a.txt").write_text("abc")
    (tmp_path / "beside.txt").write_text("host")
    ino_a, ino_d = os.stat(flash / "a.txt").st_ino, os.stat(flash / "d").st_ino
    code = """
import os, simvm_flashfs
os.umount('/'); os.mount(simvm_flashfs.FlashVfs(%r), '/'); os.chdir('/')
print(sorted(os.listdir('/..')), sorted(os.ilistdir('/')))
for p in ('../beside.txt', '/../beside.txt', 'd/../../beside.txt'):
    try:
        open(p); print('ESCAPED', p)
    except OSError as e:
        print('ERR', e.errno)
os.rename('/a.txt', '/d/b.txt')
os.chdir('d'); os.rename('b.txt', '../../c.txt'); print(os.getcwd()); os.chdir('/')
print(sorted(os.listdir('/')), os.listdir('/d'), open('c.txt').read())
""" % str(flash)
    out = run_vm(code, path=[SIMVM], cwd="/", timeout=60).split("\n")
    assert out[0] == "['a.txt', 'd'] [('a.txt', 32768, %d, 3), ('d', 16384, %d, 0)]" % (ino_a, ino_d)
    assert out[1:4] == ["ERR 2"] * 3
    assert out[4] == "/d"
    assert out[5] == "['c.txt', 'd'] [] abc"
    assert sorted(os.listdir(flash)) == ["c.txt", "d"] and (tmp_path / "beside.txt").read_text() == "host"
