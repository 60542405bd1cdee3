# Builds every FMU under fmus/ from its C sources with gcc.
# Each FMU lives in its own folder with a Makefile fragment `fmu.mk`; none yet
# (the actuator FMUs are the next issue), so this builds nothing.
FMU_DIRS := $(patsubst %/fmu.mk,%,$(wildcard */fmu.mk))

all:
ifeq ($(strip $(FMU_DIRS)),)
	@echo "[fmus] no FMU sources yet: nothing to build"
else
	@for d in $(FMU_DIRS); do $(MAKE) --no-print-directory -f fmu.mk -C $$d || exit 1; done
endif

clean:
	@for d in $(FMU_DIRS); do $(MAKE) --no-print-directory -f fmu.mk -C $$d clean; done

.PHONY: all clean
