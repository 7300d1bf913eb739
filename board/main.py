# SPDX-License-Identifier: MIT
# main.py: start the softhand controller at power-up, unless the button is held (safe boot).
#
# Safe boot: hold the button while the board powers up (or resets): main.py prints a message and returns,
# the valves stay vented (boot.py), and the REPL is free for mpremote. Ctrl-C at any later time also
# stops the controller with every valve vented (softhand_fw.app).


def _button_held():
    # The button pin reads 0 while pressed (pull-up). Demand 5 agreeing reads over ~40 ms so a bounce or
    # noise spike at power-up does not skip the controller.
    try:
        import time
        import machine
        from softhand_fw import profiles
        pin = profiles.select().get("button")
        if pin is None:
            return False
        b = machine.Pin(pin, machine.Pin.IN, machine.Pin.PULL_UP)
        for _ in range(5):
            if b.value() != 0:
                return False
            time.sleep_ms(10)
        return True
    except Exception as e:
        print("main.py: button check failed:", e)
        return False


def _main():
    if _button_held():
        print("softhand: safe boot (button held at power-up): controller not started, valves vented, REPL free")
        return
    from softhand_fw import app
    app.main()


_main()
