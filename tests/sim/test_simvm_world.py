# SPDX-License-Identifier: MIT
"""The simulated world on the real MicroPython VM: fake machine/time, virtual clock, events, resets, files.

Each test puts a small main.py on a flash folder and boots it with vm/simvm_boot.py through
softhand_sim.vmproc, exactly as the scenario runner and the pty supervisor do. Budget: ~15 s.
"""

import json
import os
import resource
import signal
import subprocess
import time

import pytest

from softhand_sim import vmproc, world_client

pytestmark = [pytest.mark.vm, pytest.mark.timeout(120)]


def boot(tmp_path, main_src, timeout=60, interactive=False, stdin=None, **cfg):
    """Boot the VM on a flash holding ``main_src`` as /main.py; returns (CompletedProcess, cfg)."""
    flash = tmp_path / "flash"
    flash.mkdir(exist_ok=True)
    (flash / "main.py").write_text(main_src)
    cfg.setdefault("state", str(tmp_path / "state.json"))
    c = vmproc.make_config(flash, interactive=interactive, **cfg)
    p = vmproc.run_once(c, tmp_path / "cfg.json", timeout=timeout, interactive=interactive, stdin=stdin)
    return p, c


def lines(p, tag):
    return [l[len(tag) :].strip() for l in p.stdout.splitlines() if l.startswith(tag)]


# ------------------------------------------------------------------------------------------ allocation
ALLOC_MAIN = r"""
import gc, micropython, time, machine
from machine import Pin, ADC, PWM, WDT
import simvm_world
W = simvm_world.world()
prof = W.profile
chans = []
if prof["adc_mux"]:
    sel = [Pin(p, Pin.OUT, value=0) for p in prof["adc_mux"]["sel"]]
    adc = ADC(Pin(prof["adc_mux"]["sig"]))
else:
    sel = None
    adcs = [ADC(Pin(p), atten=ADC.ATTN_11DB) for p in prof["bend"] + prof["force"]]
pw = [PWM(Pin(p), freq=60, duty_u16=0) for p in prof["valves"]]
btn = Pin(prof["button"], Pin.IN, Pin.PULL_UP)
led = Pin(prof["led"], Pin.OUT, value=0)
wdt = WDT(timeout=2000)
for p in pw:
    p.duty_u16(30000)
time.sleep_ms(300)

def step(k):
    # what a control step does: select + settle + read 6 channels, write 3 duties, button, LED, WDT, ticks
    t0 = time.ticks_us()
    ch = 0
    acc = 0
    while ch < 6:
        if sel is not None:
            sel[0].value(ch & 1)
            sel[1].value((ch >> 1) & 1)
            sel[2].value((ch >> 2) & 1)
            sel[3].value((ch >> 3) & 1)
            time.sleep_us(20)
            acc += adc.read_u16()
        else:
            acc += adcs[ch].read_u16()
        ch += 1
    pw[0].duty_u16(30000 + k)
    pw[1].duty_u16(31000 - k)
    pw[2].duty_u16(32000)
    led.value(k & 1)
    acc += btn.value()
    wdt.feed()
    return acc + time.ticks_diff(time.ticks_us(), t0)

gc.collect()
bad = 0
k = 0
while k < 400:
    micropython.heap_lock()
    try:
        step(k)
    except MemoryError:
        bad += 1
    micropython.heap_unlock()
    time.sleep_us(4500)        # the main loop's sleep: here the plant integrates (and may allocate)
    k += 1
print("ALLOCFAIL", bad)
print("VIRT_MS", W.now // 1000)
"""


@pytest.mark.parametrize("profile", ["pico", "esp32s3"])
def test_io_in_the_control_step_allocates_nothing(tmp_path, profile):
    p, _ = boot(tmp_path, ALLOC_MAIN, profile=profile, duration_s=5.0)
    assert lines(p, "ALLOCFAIL") == ["0"], p.stdout + p.stderr
    assert int(lines(p, "VIRT_MS")[0]) >= 400 * 4


# ------------------------------------------------------------------------------------------ speed
SPEED_MAIN = r"""
import time, utime
from machine import Pin, ADC, PWM
import simvm_world
W = simvm_world.world()
sel = [Pin(p, Pin.OUT, value=0) for p in (2, 3, 4, 5)]
adc = ADC(Pin(26))
pw = [PWM(Pin(p), freq=60, duty_u16=0) for p in (10, 11, 12)]
w0 = utime.ticks_us()
v0 = W.now
nxt = time.ticks_us()
for k in range(8000):                     # 40 s of a 200 Hz loop, 9 channels per step
    for ch in range(9):
        for i in range(4):
            sel[i].value((ch >> i) & 1)
        time.sleep_us(20)
        adc.read_u16()
    for p in pw:
        p.duty_u16(20000 + (k * 37) % 30000)
    nxt = time.ticks_add(nxt, 5000)
    d = time.ticks_diff(nxt, time.ticks_us())
    if d > 0:
        time.sleep_us(d)
print("SPEEDUP", (W.now - v0) / utime.ticks_diff(utime.ticks_us(), w0), (W.now - v0) * 1e-6)
"""


def test_world_runs_far_faster_than_real_time(tmp_path):
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    p, _ = boot(tmp_path, SPEED_MAIN, duration_s=50.0, object="plastic_cup")
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall_x, virt_s = map(float, lines(p, "SPEEDUP")[0].split())
    cpu_s = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)  # the whole VM process, boot included
    print(
        "plant + world with a 200 Hz I/O loop: %.0fx real time by CPU time, %.0fx by wall time"
        % (virt_s / cpu_s, wall_x)
    )
    # issue 3 asks >= 20x; a speed depends on the machine's load, so it is printed here and judged by
    # `make bench`, never asserted in a test (issue 12). What is checked: the loop's 40 s of virtual time ran in full.
    assert virt_s >= 39.9, virt_s


# ------------------------------------------------------------------------------------------ time, timers
def test_virtual_clock_ticks_wrap_and_timers(tmp_path):
    main = r"""
import time, machine
n = [0]
def cb(t):
    n[0] += 1
tm = machine.Timer(-1, mode=machine.Timer.PERIODIC, period=10, callback=cb)
one = [0]
def cb1(t):
    one[0] += 1
machine.Timer(-1, mode=machine.Timer.ONE_SHOT, period=35, callback=cb1)
t0 = time.ticks_ms()
time.sleep(1)
print("TIMER", n[0], one[0], time.ticks_diff(time.ticks_ms(), t0))
tm.deinit()
time.sleep_ms(100)
print("AFTER", n[0])
print("WRAP", time.ticks_add(2**30 - 5, 10), time.ticks_diff(3, 2**30 - 3))
a = time.ticks_us(); b = time.ticks_us()
print("BUSY", time.ticks_diff(b, a))
print("CAUSE", machine.reset_cause() == machine.PWRON_RESET, time.time())
"""
    p, _ = boot(tmp_path, main, duration_s=3.0)
    n, one, dt = map(int, lines(p, "TIMER")[0].split())
    assert n == 100 and one == 1 and 1000 <= dt <= 1001
    assert lines(p, "AFTER") == ["100"]
    assert lines(p, "WRAP") == ["5 6"]
    assert lines(p, "BUSY") == ["1"]  # each ticks call moves the clock by 1 us
    assert lines(p, "CAUSE")[0].split()[0] == "True"
    assert p.returncode == vmproc.EXIT_DONE


# ------------------------------------------------------------------------------------------ resets
def test_watchdog_expiry_vents_resets_and_the_world_resumes(tmp_path):
    main = r"""
import machine, time
import simvm_world
W = simvm_world.world()
print("BOOT", machine.reset_cause(), W.now // 1000, W.boots)
if machine.reset_cause() == machine.PWRON_RESET:
    pw = machine.PWM(machine.Pin(10), freq=60, duty_u16=40000)
    time.sleep_ms(500)
    print("PRESS", round(W.plant.fingers[0].s[1], 1))
    wd = machine.WDT(timeout=200)
    wd.feed()
    time.sleep_ms(150)
    wd.feed()
    time.sleep_ms(1000)            # a stalled loop: no feed
    print("NOT REACHED")
else:
    print("RESUMED", W.plant.duty, round(W.plant.fingers[0].s[1], 1))
    time.sleep_ms(300)
    print("VENTED", round(W.plant.fingers[0].s[1], 1))
"""
    p, cfg = boot(tmp_path, main, duration_s=3.0)
    assert p.returncode == vmproc.EXIT_WATCHDOG, p.stdout + p.stderr
    assert "NOT REACHED" not in p.stdout
    st = json.loads((tmp_path / "state.json").read_text())
    assert st["resume"] and st["cause"] == "wdt" and 850000 <= st["now"] <= 860000
    nxt = vmproc.next_config(cfg, p.returncode)
    assert nxt["reset_cause"] == "wdt"
    p2 = vmproc.run_once(nxt, tmp_path / "cfg.json", timeout=60)
    boot_line = lines(p2, "BOOT")[0].split()
    assert boot_line[0] == "3" and 850 <= int(boot_line[1]) <= 860 and boot_line[2] == "2"
    assert lines(p2, "RESUMED")[0].startswith("[0, 0, 0]")
    assert float(lines(p2, "VENTED")[0]) < 1.0  # valves vent after any reset
    assert p2.returncode == vmproc.EXIT_DONE


def test_machine_reset_exit_codes_headless_and_under_dash_i(tmp_path):
    main = "import machine\nprint('GOING')\nmachine.reset()\nprint('NOT REACHED')\n"
    p, _ = boot(tmp_path, main, duration_s=1.0)
    assert p.returncode == vmproc.EXIT_HARD_RESET and "NOT REACHED" not in p.stdout
    assert vmproc.exit_kind(p.returncode) == "hard"
    # under -i a SystemExit would fall into the REPL: the VM ends itself with SIGUSR1 instead
    p, _ = boot(tmp_path, main, interactive=True, stdin="", duration_s=1.0)
    assert p.returncode == -signal.SIGUSR1 and vmproc.exit_kind(p.returncode) == "hard", p.stdout
    main = "import machine\nmachine.soft_reset()\n"
    p, _ = boot(tmp_path, main, duration_s=1.0)
    assert vmproc.exit_kind(p.returncode) == "soft"
    # from the REPL (after main.py): the exit status itself
    p, _ = boot(tmp_path, "print('hi')\n", interactive=True, stdin="import machine\nmachine.reset()\n", duration_s=1.0)
    assert p.returncode == vmproc.EXIT_HARD_RESET, p.stdout + p.stderr


def test_main_py_errors_print_the_micropython_way(tmp_path):
    p, _ = boot(tmp_path, "x = 1\nprint('START')\nopen('/nope.txt')\n", duration_s=0.5)
    out = p.stdout
    assert "Traceback (most recent call last):" in out and 'File "main.py", line 3' in out
    assert "OSError: [Errno 2] ENOENT" in out
    assert "simvm_" not in out  # the simulator's own frames are hidden


def test_files_are_confined_to_the_flash(tmp_path):
    main = r"""
import os
open("/written.txt", "w").write("x")
print("LS", sorted(os.listdir("/")))
try:
    open("/../outside.txt", "w").write("y")
except OSError as e:
    print("ERR", e)
"""
    p, _ = boot(tmp_path, main, duration_s=0.2)
    assert (tmp_path / "flash" / "written.txt").exists()
    assert not (tmp_path / "outside.txt").exists()
    assert lines(p, "LS") == ["['main.py', 'written.txt']"]


# ------------------------------------------------------------------------------------------ events
def test_scenario_events_button_bounce_faults_and_truth(tmp_path):
    main = r"""
import time
from machine import Pin, ADC, PWM
import simvm_world
W = simvm_world.world()
btn = Pin(15, Pin.IN, Pin.PULL_UP)
sel = [Pin(p, Pin.OUT, value=0) for p in (2, 3, 4, 5)]
adc = ADC(Pin(26))
def rd(ch):
    for i in range(4):
        sel[i].value((ch >> i) & 1)
    time.sleep_us(20)
    return adc.read_u16()
edges = 0
last = btn.value()
t_end = time.ticks_add(time.ticks_ms(), 1000)
while time.ticks_diff(t_end, time.ticks_ms()) > 0:
    v = btn.value()
    if v != last:
        edges += 1
        last = v
    time.sleep_us(50)
print("EDGES", edges, last)
print("FORCE2", rd(4))
time.sleep_ms(700)
print("FORCE2_OPEN", rd(4), "BEND1_SHORT", rd(0))
"""
    evs = [
        {"t": 0.1, "do": "press_button", "hold_s": 0.3, "bounce": 3},
        {"t": 0.5, "do": "load", "finger": 2, "mass_g": 108.2},
        {"t": 1.5, "do": "fault", "kind": "open", "channel": "force2"},
        {"t": 1.5, "do": "fault", "kind": "short", "channel": "bend", "finger": 1},
    ]
    truth = tmp_path / "truth.jsonl"
    p, _ = boot(tmp_path, main, duration_s=2.0, events=evs, truth=str(truth))
    e, last = map(int, lines(p, "EDGES")[0].split())
    assert e > 2 and e % 2 == 0 and last == 1  # chatter at both edges, released at the end
    assert int(lines(p, "FORCE2")[0]) > 20000  # 108.2 g on the FSR
    parts = lines(p, "FORCE2_OPEN")[0].split()
    assert int(parts[0]) < 200 and int(parts[2]) > 65000
    recs = [json.loads(l) for l in truth.read_text().splitlines()]
    assert 195 <= len(recs) <= 205  # every 10 ms of virtual time
    assert set(recs[-1]) >= {"t", "force_n", "angle_deg", "pressure_kpa", "object", "lift_m", "rotation_deg"}


def test_control_fifo_events_in_real_time_mode(tmp_path):
    fifo = tmp_path / "ctl.fifo"
    os.mkfifo(fifo)
    main = r"""
import time, utime
from machine import Pin
import simvm_world
W = simvm_world.world()
btn = Pin(15, Pin.IN, Pin.PULL_UP)
print("READY")
w0 = utime.ticks_ms(); v0 = W.now
while btn.value() == 1 and utime.ticks_diff(utime.ticks_ms(), w0) < 5000:
    time.sleep_ms(10)
print("PRESSED", btn.value(), utime.ticks_diff(utime.ticks_ms(), w0) < 5000)
time.sleep_ms(200)
print("RATE", (W.now - v0) / 1000 / utime.ticks_diff(utime.ticks_ms(), w0))
"""
    flash = tmp_path / "flash"
    flash.mkdir()
    (flash / "main.py").write_text(main)
    argv, env = vmproc.build_command(
        interactive=False, flash_dir=str(flash), control=str(fifo), realtime=True, speed=2.0, duration_s=30.0
    )
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "READY"
        time.sleep(0.3)
        world_client.send_event(fifo, {"do": "press_button", "hold_s": 1.0})
        out = proc.stdout.readline().split()
        assert out[:3] == ["PRESSED", "0", "True"]
        rate = float(proc.stdout.readline().split()[1])
        assert 1.5 < rate < 2.5  # virtual time follows the wall clock x speed
    finally:
        proc.kill()
        proc.communicate(timeout=10)
    with pytest.raises(ValueError):
        world_client.send_event(fifo, {"do": "explode"})


def test_flash_listing_hides_the_simulator(tmp_path):
    main = "import os\nprint('LS', sorted(os.listdir('/')))\nimport simvm_world\nprint('COLD', simvm_world.COLD_PATH)\n"
    p, _ = boot(tmp_path, main, duration_s=0.1)
    assert lines(p, "LS") == ["['main.py']"]


def test_stall_starves_the_watchdog_and_jig_holds_a_finger(tmp_path):
    main = r"""
import machine, time
import simvm_world
W = simvm_world.world()
if machine.reset_cause() == machine.PWRON_RESET:
    wd = machine.WDT(timeout=500)
    t0 = time.ticks_ms()
    while True:                       # a healthy loop: feeds every 10 ms ...
        wd.feed()
        time.sleep_ms(10)             # ... until the stall event blocks one of these sleeps for 2 s
        if time.ticks_diff(time.ticks_ms(), t0) > 5000:
            print("NO RESET")
            break
"""
    evs = [{"t": 0.3, "do": "stall", "s": 2.0}, {"t": 0.1, "do": "jig", "finger": 2, "angle_deg": 90}]
    truth = tmp_path / "truth.jsonl"
    p, _ = boot(tmp_path, main, duration_s=4.0, events=evs, truth=str(truth), truth_period_ms=50)
    assert p.returncode == vmproc.EXIT_WATCHDOG and "NO RESET" not in p.stdout, p.stdout + p.stderr
    st = json.loads((tmp_path / "state.json").read_text())
    assert 800000 <= st["now"] <= 820000  # stalled from 0.3 s, reset 500 ms after the last feed
    recs = [json.loads(l) for l in truth.read_text().splitlines()]
    assert recs[-1]["angle_deg"][1] == 90.0 and recs[-1]["angle_deg"][0] == 0.0  # the jig (calibrate bend)


def test_button_held_at_power_up_reads_pressed_at_once(tmp_path):
    main = "from machine import Pin\nb = Pin(15, Pin.IN, Pin.PULL_UP)\nprint('BTN', b.value())\n"
    p, _ = boot(tmp_path, main, duration_s=0.5, events=[{"t": 0.0, "do": "press_button", "hold_s": 2.0}])
    assert lines(p, "BTN") == ["0"], p.stdout  # safe boot (issue 5) sees the held button
    p, _ = boot(tmp_path, main, duration_s=0.5, events=[{"t": 0.1, "do": "press_button", "hold_s": 2.0}])
    assert lines(p, "BTN") == ["1"]
