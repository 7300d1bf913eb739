# SPDX-License-Identifier: MIT
"""A simulator whose set-up fails must not leave a VM running on the host's own filesystem.

(Seen during development: a truth path in a folder that did not exist made the set-up raise, the VM fell
into its -i REPL with the host's / mounted, and a deploy wrote the firmware into the host's root.)
"""

import subprocess

from softhand_sim import vmproc


def _run(tmp_path, interactive):
    argv, env = vmproc.build_command(
        interactive=interactive,
        flash_dir=str(tmp_path / "flash"),
        truth="no/such/folder/truth.jsonl",
        config_path=str(tmp_path / "cfg.json"),
    )
    # a REPL that survived would execute this and create the marker on the host filesystem
    probe = "open(%r, 'w').write('unconfined')\r\n" % str(tmp_path / "marker")
    return subprocess.run(argv, env=env, input=probe, capture_output=True, text=True, timeout=60, cwd=str(tmp_path))


def test_failed_setup_ends_the_interactive_vm(tmp_path):
    p = _run(tmp_path, interactive=True)
    assert "simulator set-up failed" in p.stdout, p.stdout + p.stderr
    assert p.returncode != 0
    assert not (tmp_path / "marker").exists()


def test_failed_setup_ends_a_headless_vm_with_the_error_code(tmp_path):
    p = _run(tmp_path, interactive=False)
    assert "simulator set-up failed" in p.stdout, p.stdout + p.stderr
    assert p.returncode == vmproc.EXIT_ERROR
