# SPDX-License-Identifier: MIT
# code.py: CircuitPython's main.py. Starts the softhand controller at power-up and after every reload,
# unless the button is held (safe boot), exactly as board/main.py does on MicroPython.
#
# The firmware is the same package (lib/softhand_fw): app.build() finds no ``machine`` module and picks the
# HAL backend hal_circuitpy (analogio, pwmio, digitalio, keypad, supervisor, microcontroller).
# Safe boot: hold the button while the board starts: code.py prints a message and returns, the valves
# stay vented, the REPL is free. CircuitPython's own safe mode (reset pressed twice) skips boot.py and
# code.py altogether. Ctrl-C at any later time stops the controller with every valve vented (app.py).


def _button_held():
    # The button pin reads False while pressed (pull-up). Demand 5 agreeing reads over ~40 ms so a
    # bounce or noise spike at power-up does not skip the controller. Plain digitalio, not keypad: this
    # runs before the controller owns the pin, and is released (deinit) before it does.
    try:
        import time
        import digitalio
        from softhand_fw import hal_circuitpy, profiles
        pin = profiles.select().get("button")
        if pin is None:
            return False
        b = digitalio.DigitalInOut(hal_circuitpy.gpio(pin))
        try:
            b.switch_to_input(pull=digitalio.Pull.UP)
            for _ in range(5):
                if b.value:
                    return False
                time.sleep(0.01)
            return True
        finally:
            b.deinit()
    except Exception as e:
        print("code.py: button check failed:", e)
        return False


def _main():
    if _button_held():
        print("softhand: safe boot (button held at start): controller not started, valves vented, REPL free")
        return
    from softhand_fw import app
    app.main()


_main()
