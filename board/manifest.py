# SPDX-License-Identifier: MIT
# MicroPython frozen manifest: the softhand firmware and the shared package, frozen into a board's flash.
#
#   make -C ports/rp2 BOARD=RPI_PICO FROZEN_MANIFEST=/abs/path/to/softhand/board/manifest.py
#
# Paths are relative to this file (board/). Frozen code runs from flash: the heap holds only the objects,
# and viper functions (softhand_shared._native) become machine code if the port has the native emitter.
# boot.py and main.py stay files on the board's filesystem (mpremote cp), so they can be edited there.
# To keep the port's own frozen modules (asyncio, ...) as well, add: include("$(PORT_DIR)/boards/manifest.py")
package("softhand_fw")
package("softhand_shared", base_path="../shared")
