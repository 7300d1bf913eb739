# USER_C_MODULES entry for the QEMU reference build (tools/arm/build.py): only a clock for littlefs.
SOFTHAND_QEMU_DIR := $(USERMOD_DIR)
SRC_USERMOD_C += $(SOFTHAND_QEMU_DIR)/hal_time_ns.c
